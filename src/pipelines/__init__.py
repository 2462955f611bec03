"""Application layer: training, evaluation, counting and demo runners over the libraries below."""
