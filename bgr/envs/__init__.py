"""TorchRL environments over any registered backend."""
