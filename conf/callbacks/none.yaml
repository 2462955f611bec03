# No callbacks (quick checks).
