"""Fixtures shared by the test modules."""

import json

import pytest


@pytest.fixture
def save_without_params(tmp_path):
    """``save(model, names) -> path``: the model saved as a file written before the parameters ``names`` existed."""
    import safetensors.numpy
    from safetensors import safe_open

    from cortexdev import io

    def save(model, names):
        io.save(model, tmp_path / "new.safetensors")
        with safe_open(tmp_path / "new.safetensors", "np") as f:
            metadata, tensors = f.metadata(), {name: f.get_tensor(name) for name in f.keys()}
        params = json.loads(metadata["params"])
        for name in names:
            del params[name]
        metadata["params"] = json.dumps(params)
        metadata["checksum"] = io._checksum(metadata, tensors)
        safetensors.numpy.save_file(tensors, tmp_path / "old.safetensors", metadata)
        return tmp_path / "old.safetensors"

    return save
