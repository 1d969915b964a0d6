"""Fixtures shared by the test modules, and one BLAS thread for every test.

Float32 products are exact functions of their inputs only with one BLAS
thread: with several, OpenBLAS splits a batch differently from a single
sample, and "a batch equals its samples one by one" holds only to rounding.
The benchmarks measured one thread faster here anyway (docs/benchmarks.md).
"""

import json
import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import pytest  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

threadpool_limits(1)  # in case NumPy was loaded before this file (a plugin), and read the variables then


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
