"""Target codec: windows <-> training targets and network maps <-> windows (below datasets and models)."""
