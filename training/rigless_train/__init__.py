"""rigless training package: data types, graph batching, the pose-transfer network, losses,
training loop and weight export (see docs/network.md and docs/weights-format.md)."""
