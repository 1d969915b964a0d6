"""A two-head CNN peer of the Where-What Network (§5.8), trained on the same stimuli.

The peer is an ordinary supervised convolutional network with two heads on a
shared trunk: "what" (cross-entropy over the object types) and "where"
(cross-entropy over the 20 x 20 = 400 positions of the object's top-left
corner; the predicted position is the arg-max class, turned into (row, col)).
A classification head over positions was chosen over regressing (row, col):
see ``Config.position_head``; both are implemented and the regression variant
is the one-flag alternative.

Same data, same presentations as :mod:`cortexdev.experiments.wwn`:

- ``Config.objects``, ``masks`` and ``n_test_instances`` are the WWN
  experiment's (the paper task by default), and so are the draws below;
- one ``numpy.random.default_rng(seed)`` drives all stimuli; the test set is
  drawn from it first, ``where_what_stimuli(objects, natural_images("test"),
  rng=rng)`` (every (type, position) pair once, 2 000 images on the held-out
  backgrounds), then each epoch draws a fresh ``where_what_stimuli(objects,
  natural_images("train"), rng=rng)`` (2 000 images on the training
  backgrounds). With the same seed, the CNN therefore sees exactly the images
  the WWN sees in ``cortexdev wwn --seed SEED`` (paper objects, no masks) and
  is tested on exactly its test set;
- each epoch is one pass over that epoch's 2 000 stimuli in the order they
  come (they are already in random order), in minibatches of
  ``batch_size`` (16: online-ish) with Adam: 2 000 presentations per epoch,
  as for the WWN;
- after every epoch the network is tested (free viewing only: a CNN has no
  top-down attention modes) on the fixed test set: recognition rate and mean
  Euclidean error in pixels between predicted and true (row, col).

Each image is standardised on its own (zero mean, unit variance) before it
enters the network, the counterpart of the WWN's mean-centred windows.

PyTorch is an optional dependency, imported inside the functions so that the
package imports without it: ``pip install -e ".[torch]"``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from cortexdev.data import natural_image_names, natural_images, where_what_stimuli
from cortexdev.data.fashion import FASHION_MNIST_PER_CLASS

__all__ = ["Config", "run", "build_model", "predict", "evaluate", "stimuli", "require_torch"]

_POSITION_HEADS = ("classification", "regression")


@dataclass
class Config:
    """CNN baseline settings; the data protocol follows :class:`cortexdev.experiments.wwn.Config`."""

    epochs: int = 30
    """Training epochs; one epoch is one pass over a fresh epoch of the task (every type at every position once)."""
    seed: int = 0
    """Seeds the stimuli (as the WWN experiment's seed), torch and numpy."""
    batch_size: int = 16
    """Minibatch size (small: close to online learning)."""
    lr: float = 1e-3
    """Adam learning rate."""
    weight_decay: float = 0.0
    """Adam weight decay."""
    channels: tuple[int, int] = (16, 32)
    """Output channels of conv 5x5 and conv 3x3 (each followed by ReLU and 2x2 max-pooling)."""
    hidden: int = 128
    """Width of the fully connected layer shared by both heads."""
    position_head: str = "classification"
    """"classification": cross-entropy over the 400 positions (arg-max gives (row, col));
    "regression": mean squared error on (row, col) scaled to [0, 1], rounded and clipped at test time."""
    position_weight: float = 1.0
    """Weight of the position loss against the type loss."""
    threads: int = 1
    """torch.set_num_threads (1: one core, as the WWN benchmark)."""
    test_batch: int = 64
    """Images per forward pass at test time."""
    objects: str = "paper"
    """The WWN experiment's objects (:func:`cortexdev.experiments.wwn.load_objects`): "paper",
    "fashion-mnist" or a folder; classes of instances are tested on their held-out instances."""
    masks: bool = False
    """Paste objects through their masks, as the WWN experiment's ``masks``."""
    instances: int = FASHION_MNIST_PER_CLASS
    """As the WWN experiment's: with "fashion-mnist", training instances per class (its whole training split)."""
    n_test_instances: int = 1
    """As the WWN experiment's: with classes of instances, test images drawn per (class, position)."""
    test_instances: int = 50
    """As the WWN experiment's: with "fashion-mnist", test items per class (of its 1 000)."""


def require_torch():
    """Import and return torch, or raise an ImportError that says how to install it."""
    try:
        import torch
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the CNN baseline needs PyTorch, an optional dependency: pip install -e \".[torch]\""
        ) from error
    return torch


def stimuli(config: Config):
    """(objects, names, test, epoch_stimuli) with the WWN experiment's rng convention.

    ``test`` is (images, positions, types) on the test backgrounds, drawn first
    from ``np.random.default_rng(config.seed)``; ``epoch_stimuli()`` draws the
    next training epoch from the same generator.
    """
    from cortexdev.experiments.wwn import load_objects

    rng = np.random.default_rng(config.seed)
    objects, masks, names = load_objects(config.objects, seed=config.seed, instances=config.instances)
    test_objects, test_masks, _ = load_objects(config.objects, seed=config.seed, split="test",
                                               test_instances=config.test_instances)
    train_bg, test_bg = natural_images("train"), natural_images("test")
    n_positions = 40 - 21 + 1
    n_test = None if config.n_test_instances == 1 else config.n_test_instances * len(names) * n_positions**2
    test = where_what_stimuli(test_objects, test_bg, masks=test_masks if config.masks else None, n=n_test, rng=rng)

    def epoch_stimuli():
        return where_what_stimuli(objects, train_bg, masks=masks if config.masks else None, rng=rng)

    return objects, names, test, epoch_stimuli


def _standardise(images: np.ndarray) -> np.ndarray:
    images = np.asarray(images, dtype=np.float32)
    flat = images.reshape(len(images), -1)
    mean = flat.mean(axis=1, keepdims=True)
    std = flat.std(axis=1, keepdims=True)
    return ((flat - mean) / np.maximum(std, 1e-6)).reshape(images.shape)


def build_model(config: Config, n_types: int, input_size: int = 40, n_positions: int = 20):
    """The two-head CNN: conv5x5 -> ReLU -> pool2 -> conv3x3 -> ReLU -> pool2 -> fc -> (type, position)."""
    torch = require_torch()
    nn = torch.nn
    if config.position_head not in _POSITION_HEADS:
        raise ValueError(f"position_head must be one of {_POSITION_HEADS}, got {config.position_head!r}")
    c1, c2 = config.channels
    side = input_size // 4

    class TwoHeadCNN(nn.Module):
        def __init__(self):
            super().__init__()
            self.trunk = nn.Sequential(
                nn.Conv2d(1, c1, 5, padding=2), nn.ReLU(), nn.MaxPool2d(2),
                nn.Conv2d(c1, c2, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
                nn.Flatten(), nn.Linear(c2 * side * side, config.hidden), nn.ReLU(),
            )
            self.what = nn.Linear(config.hidden, n_types)
            n_out = n_positions**2 if config.position_head == "classification" else 2
            self.where = nn.Linear(config.hidden, n_out)

        def forward(self, x):
            h = self.trunk(x)
            return self.what(h), self.where(h)

    return TwoHeadCNN()


def n_parameters(model) -> int:
    return int(sum(p.numel() for p in model.parameters()))


def _loss(config: Config, model, x, positions, types, n_positions: int):
    torch = require_torch()
    f = torch.nn.functional
    what, where = model(x)
    loss = f.cross_entropy(what, types)
    if config.position_head == "classification":
        loss_p = f.cross_entropy(where, positions[:, 0] * n_positions + positions[:, 1])
    else:
        loss_p = f.mse_loss(where, positions.to(where.dtype) / (n_positions - 1))
    return loss + config.position_weight * loss_p


def train_epoch(config: Config, model, optimizer, images, positions, types, n_positions: int = 20) -> None:
    """One pass over the stimuli in their order, minibatches of ``config.batch_size``."""
    torch = require_torch()
    model.train()
    x_all = torch.from_numpy(_standardise(images)[:, None])
    p_all = torch.from_numpy(np.asarray(positions, dtype=np.int64))
    t_all = torch.from_numpy(np.asarray(types, dtype=np.int64))
    for start in range(0, len(x_all), config.batch_size):
        batch = slice(start, start + config.batch_size)
        optimizer.zero_grad(set_to_none=True)
        _loss(config, model, x_all[batch], p_all[batch], t_all[batch], n_positions).backward()
        optimizer.step()


def predict(config: Config, model, images, n_positions: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(positions (N, 2), types (N,)) of a batch of images, no gradients."""
    torch = require_torch()
    model.eval()
    x_all = torch.from_numpy(_standardise(images)[:, None])
    out_p, out_t = [], []
    with torch.inference_mode():
        for start in range(0, len(x_all), config.test_batch):
            what, where = model(x_all[start : start + config.test_batch])
            out_t.append(what.argmax(1).numpy())
            if config.position_head == "classification":
                k = where.argmax(1).numpy()
                out_p.append(np.column_stack(np.divmod(k, n_positions)))
            else:
                rc = np.rint(where.numpy() * (n_positions - 1))
                out_p.append(np.clip(rc, 0, n_positions - 1).astype(np.int64))
    return np.concatenate(out_p), np.concatenate(out_t)


def evaluate(config: Config, model, images, positions, types, n_positions: int = 20) -> dict:
    """Free-viewing recognition rate and mean Euclidean position error (px)."""
    pred_p, pred_t = predict(config, model, images, n_positions)
    return {
        "recognition": float(np.mean(pred_t == np.asarray(types))),
        "position_error_px": float(np.mean(np.linalg.norm(pred_p - np.asarray(positions), axis=1))),
    }


def run(config: Config = Config(), progress: Callable[[int, dict], None] | None = None) -> dict:
    """Train the CNN for ``config.epochs`` epochs of the WWN experiment's task, testing after each.

    Returns a dict: ``config``, ``objects``, ``backgrounds``, ``n_test``,
    ``n_parameters``, ``epochs`` (per epoch: ``epoch``, ``free``:
    {``recognition``, ``position_error_px``}, ``train_seconds``,
    ``test_seconds``), the last epoch's ``recognition`` and
    ``position_error_px``, ``train_seconds`` (total), ``presentations``
    (total training images), ``test_images_per_second`` (last test) and
    ``model``, the trained ``torch.nn.Module`` (drop it before ``json.dump``).
    """
    torch = require_torch()
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    np.random.seed(config.seed)
    _, names, test, epoch_stimuli = stimuli(config)
    n_positions = 40 - 21 + 1
    model = build_model(config, n_types=len(names), n_positions=n_positions)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    epochs, presentations = [], 0
    for epoch in range(1, config.epochs + 1):
        images, positions, types = epoch_stimuli()
        start = time.perf_counter()
        train_epoch(config, model, optimizer, images, positions, types, n_positions)
        train_seconds = time.perf_counter() - start
        presentations += len(images)
        start = time.perf_counter()
        scores = evaluate(config, model, *test, n_positions=n_positions)
        row = {"epoch": epoch, "free": scores, "train_seconds": train_seconds,
               "test_seconds": time.perf_counter() - start}
        epochs.append(row)
        if progress is not None:
            progress(epoch, row)
    last = epochs[-1]
    return {
        "config": asdict(config),
        "objects": list(names),
        "backgrounds": {"train": natural_image_names("train"), "test": natural_image_names("test")},
        "n_test": int(len(test[0])),
        "n_parameters": n_parameters(model),
        "epochs": epochs,
        "recognition": last["free"]["recognition"],
        "position_error_px": last["free"]["position_error_px"],
        "train_seconds": float(sum(e["train_seconds"] for e in epochs)),
        "presentations": presentations,
        "test_images_per_second": float(len(test[0]) / last["test_seconds"]),
        "model": model,
    }
