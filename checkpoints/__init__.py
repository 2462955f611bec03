"""The shipped model files (NAME.safetensors + NAME.yaml), shipped inside the package; see README.md here."""
