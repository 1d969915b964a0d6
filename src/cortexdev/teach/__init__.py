"""A teaching interface in the browser (§4.7.3, Fig. 2.12): label, reward, steer and watch the networks develop.

``cortexdev teach`` serves a local web application (FastAPI, uvicorn) with
three workspaces, each over one network saved under ``--state DIR``:

- :mod:`~cortexdev.teach.pathway`: step through scene frames, label their
  attention windows, train, test (the sensorimotor pathway);
- :mod:`~cortexdev.teach.navigation`: a CarRacing track frame by frame; reward
  or punish the boundary types the agent attends to, set the heading, drive;
- :mod:`~cortexdev.teach.wwn`: the Where-What Network's three attention modes
  on a stimulus or an uploaded image.

:func:`create_app` builds the application (for tests and for embedding);
:func:`serve` runs it. Needs the ``teach`` extra (``pip install cortexdev[teach]``).
"""

from cortexdev.teach.server import create_app, serve

__all__ = ["create_app", "serve"]
