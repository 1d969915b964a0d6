"""Peers of the navigation agent's heading (Table 2.1): a linear regression and a small ALVINN-style CNN.

Both see what the agent sees: the 160×80 road view (pixels scaled to [0, 1])
and the desired path (metres / ``agent.PATH_SCALE``), and regress the
teacher's heading (radians) by batch supervised learning.

- :class:`LinearHeading`: ridge regression (scikit-learn) on the 38 400
  pixels and the 20 path numbers; with more pixels than frames, plain least
  squares interpolates the training set, so a small ridge penalty is used.
- :class:`RoadVectorHeading`: ridge regression on the seventh tree's own
  26-d input (the road vector from a trained agent's covert level, and the
  path): the heading tree's peer on identical input, which separates what
  the tree loses from what the five boundary types lose.
- :class:`CNNHeading`: in the spirit of ALVINN (Pomerleau 1989): the view
  halved to 40×80, two strided 5×5 convolutions, a hidden layer that also
  receives the path, one output. PyTorch is optional and imported on use;
  :func:`require_torch` says how to install it.
"""

from __future__ import annotations

import numpy as np
from sklearn.linear_model import Ridge

from cortexdev.navigation.agent import PATH_SCALE, road_vector

__all__ = ["CNNHeading", "LinearHeading", "RoadVectorHeading", "require_torch"]


def _pixels(views) -> np.ndarray:
    views = np.asarray(views)
    if views.ndim != 4 or views.shape[1:] != (80, 160, 3):
        raise ValueError(f"views must be (n, 80, 160, 3) road views, got shape {views.shape}")
    return views.astype(np.float32) / 255.0


def _path_inputs(paths, n: int) -> np.ndarray:
    paths = np.asarray(paths, dtype=np.float32)
    if paths.shape != (n, 10, 2):
        raise ValueError(f"paths must have shape ({n}, 10, 2), got {paths.shape}")
    return paths.reshape(n, -1) / PATH_SCALE


class LinearHeading:
    """Ridge regression of the heading on the view's pixels and the path."""

    def __init__(self, alpha: float = 10.0):
        self.alpha = alpha

    def _inputs(self, views, paths) -> np.ndarray:
        pixels = _pixels(views)
        return np.hstack([pixels.reshape(len(pixels), -1), _path_inputs(paths, len(pixels))])

    def fit(self, views, paths, headings) -> "LinearHeading":
        self.model_ = Ridge(alpha=self.alpha).fit(self._inputs(views, paths), np.asarray(headings, dtype=np.float64))
        return self

    def predict(self, views, paths) -> np.ndarray:
        return self.model_.predict(self._inputs(views, paths))


class RoadVectorHeading:
    """Ridge regression of the heading on what the heading tree reads: the road vector and the path.

    ``agent`` is a :class:`~cortexdev.navigation.agent.NavigationAgent` whose
    covert level is trained; its :meth:`~cortexdev.navigation.agent.NavigationAgent.locate`
    gives the six attended boundary locations of each frame, and
    :func:`~cortexdev.navigation.agent.road_vector` the 26-d input.
    """

    def __init__(self, agent, alpha: float = 10.0):
        self.agent = agent
        self.alpha = alpha

    def _inputs(self, views, paths) -> np.ndarray:
        views = np.asarray(views)
        _path_inputs(paths, len(views))  # the same shape check as the other peers
        return road_vector(self.agent.locate(views), paths, self.agent.n_types)

    def fit(self, views, paths, headings) -> "RoadVectorHeading":
        self.model_ = Ridge(alpha=self.alpha).fit(self._inputs(views, paths), np.asarray(headings, dtype=np.float64))
        return self

    def predict(self, views, paths) -> np.ndarray:
        return self.model_.predict(self._inputs(views, paths))


def require_torch():
    """The ``torch`` module, or an ImportError that says how to get it."""
    try:
        import torch
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError("the CNN baseline needs PyTorch: pip install -e '.[torch]'") from error
    return torch


class CNNHeading:
    """A small ALVINN-style convolutional regressor of the heading (view + path), trained with Adam.

    Parameters
    ----------
    epochs : int
        Passes over the training frames.
    batch_size : int
    learning_rate : float
    random_state : int
        Seeds torch's initial weights and the minibatch order.
    """

    def __init__(self, epochs: int = 20, batch_size: int = 32, learning_rate: float = 1e-3, random_state: int = 0):
        self.epochs = epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.random_state = random_state

    @staticmethod
    def _tensors(torch, views, paths):
        pixels = _pixels(views)
        halved = pixels.reshape(len(pixels), 40, 2, 80, 2, 3).mean(axis=(2, 4))
        images = torch.from_numpy(np.ascontiguousarray(halved.transpose(0, 3, 1, 2)))
        return images, torch.from_numpy(_path_inputs(paths, len(pixels)))

    def _build(self, torch):
        nn = torch.nn

        class Network(nn.Module):
            def __init__(self):
                super().__init__()
                self.retina = nn.Sequential(
                    nn.Conv2d(3, 16, 5, stride=2), nn.ReLU(), nn.Conv2d(16, 32, 5, stride=2), nn.ReLU(), nn.Flatten())
                self.hidden = nn.Sequential(nn.Linear(32 * 7 * 17 + 20, 64), nn.ReLU(), nn.Linear(64, 1))

            def forward(self, images, paths):
                return self.hidden(torch.cat([self.retina(images), paths], dim=1))[:, 0]

        return Network()

    def fit(self, views, paths, headings) -> "CNNHeading":
        torch = require_torch()
        torch.manual_seed(self.random_state)
        images, path_inputs = self._tensors(torch, views, paths)
        targets = torch.as_tensor(np.asarray(headings, dtype=np.float32))
        self.network_ = self._build(torch)
        optimiser = torch.optim.Adam(self.network_.parameters(), lr=self.learning_rate)
        rng = np.random.default_rng(self.random_state)
        self.network_.train()
        for _ in range(self.epochs):
            order = torch.from_numpy(rng.permutation(len(targets)))
            for start in range(0, len(order), self.batch_size):
                batch = order[start:start + self.batch_size]
                loss = torch.mean((self.network_(images[batch], path_inputs[batch]) - targets[batch]) ** 2)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
        return self

    def predict(self, views, paths) -> np.ndarray:
        torch = require_torch()
        images, path_inputs = self._tensors(torch, views, paths)
        self.network_.eval()
        with torch.no_grad():
            return self.network_(images, path_inputs).numpy().astype(np.float64)
