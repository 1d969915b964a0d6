"""§5.8: the Where-What Network on objects in natural backgrounds, tested after every epoch.

Training uses every (object, position) pair once per epoch on the training
backgrounds; after each epoch the network is tested, learning frozen, on all
pairs pasted on the held-out test backgrounds, in the three attention modes:
free viewing (bottom-up), position given (PM imposed: what is there?) and
type given (TM imposed: where is it?).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from cortexdev import io
from cortexdev.data import fashion_objects, natural_image_names, natural_images, paper_objects, where_what_stimuli
from cortexdev.wwn import WhereWhatNetwork

__all__ = [
    "Config", "Result", "run", "run_variants", "validate", "write", "load_objects", "DISSERTATION", "LITERAL_VARIANTS",
]

# The choices a literal reading of §5.3-5.7 leaves open, and the five additions
# (recruitment in V2 and in PP/IT, the centre-surround stage, the type gate,
# PP's feedback gain), each flipped
# alone, and all flipped together (the literal network).
LITERAL_VARIANTS = {
    "neighbourhood in PP/IT too": {"neighbourhood_layers": "all"},
    "unfired neurons may win": {"exclude_unfired": False},
    "raw (uncentred) windows": {"center_windows": False},
    "unnormalised windows": {"normalize_windows": False},
    "global top-1 under the pulvinar": {"pulvinar_winner": "global"},
    "separate L4 / L2-3 top-1 (Eq. 5.4-5.5)": {"competition": "separate"},
    "no recruitment of idle neurons": {"recruit_below": 0.0},
    "no recruitment in PP/IT": {"premotor_recruit_below": 0.0},
    "no centre-surround (LGN) stage": {"surround_sigma": 0.0},
    "no type gate in V2": {"type_gate": 0.0},
    "PP feedback at full gain (Eq. 5.3)": {"pp_feedback_gain": 1.0},
}
LITERAL_VARIANTS["all literal"] = {k: v for d in LITERAL_VARIANTS.values() for k, v in d.items()}

DISSERTATION = {"epochs": 30, "recognition": 0.95, "position_error_px": 1.1, "n_types": 5, "positions": 400}


@dataclass
class Config:
    """Where-What experiment settings; defaults are the dissertation's."""

    epochs: int = 30
    """Training epochs; one epoch presents every (object, position) pair once."""
    objects: str = "paper"
    """"paper" (five objects cut from bundled photographs), "fashion-mnist"
    (ten classes, a different instance at every presentation) or a folder of
    images (one object per file, resized to object_size)."""
    masks: bool = False
    """Paste objects through their masks (the background shows around them); False pastes the square."""
    n_test_instances: int = 1
    """For fashion-mnist: test instances drawn per (class, position)."""
    seed: int = 0
    """Seeds the network and the stimuli."""
    network: dict = field(default_factory=dict)
    """Extra WhereWhatNetwork parameters (e.g. the literal variants)."""
    baseline: bool = False
    """Also train the two-head CNN peer (``cortexdev.experiments.wwn_baseline``, needs torch) on the same stimuli."""


@dataclass
class Result:
    config: Config
    network: WhereWhatNetwork
    names: list
    metrics: dict


def load_objects(spec: str, size: int = 21, seed: int = 0):
    """(objects, masks, names) for ``Config.objects``.

    "paper": five objects from bundled photographs; "fashion-mnist": per
    class a stack of 200 training instances (test instances come from the
    test split, see :func:`run`); a folder: every image file in it, grey,
    resized to ``size`` (masks: where the object differs from its border colour).
    """
    if spec == "paper":
        return paper_objects(size, with_masks=True)
    if spec == "fashion-mnist":
        return fashion_objects(200, size=size, split="train", rng=seed)
    folder = Path(spec)
    if not folder.is_dir():
        raise ValueError(f"objects must be 'paper', 'fashion-mnist' or a folder of images, got {spec!r}")
    from skimage import io as skio
    from skimage.color import rgb2gray, rgba2rgb
    from skimage.transform import resize

    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"))
    if len(files) < 2:
        raise ValueError(f"the folder {folder} must hold at least two images, found {len(files)}")
    objects, masks = [], []
    for f in files:
        image = skio.imread(f)
        if image.ndim == 3 and image.shape[2] == 4:
            image = rgba2rgb(image)
        if image.ndim == 3:
            image = rgb2gray(image)
        image = resize(np.asarray(image, dtype=np.float64), (size, size), anti_aliasing=True)
        image = (image - image.min()) / max(image.max() - image.min(), 1e-12)
        border = np.median(np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]]))
        objects.append(image)
        masks.append(np.abs(image - border) > 0.05)
    return np.array(objects), np.array(masks), [f.stem for f in files]


def run(config: Config = Config(), progress: Callable[[int, dict], None] | None = None) -> Result:
    """Train for ``config.epochs`` epochs, testing in the three modes after each."""
    rng = np.random.default_rng(config.seed)
    objects, masks, names = load_objects(config.objects, seed=config.seed)
    use_masks = masks if config.masks else None
    train_bg, test_bg = natural_images("train"), natural_images("test")
    if config.objects == "fashion-mnist":
        test_objects, test_masks, _ = fashion_objects(50, split="test", rng=config.seed)
    else:
        test_objects, test_masks = objects, masks
    n_pos = 40 - 21 + 1
    *test, test_sources = where_what_stimuli(
        test_objects, test_bg, masks=test_masks if config.masks else None,
        n=None if config.n_test_instances == 1 else config.n_test_instances * len(names) * n_pos**2, rng=rng,
        return_backgrounds=True,
    )
    test = tuple(test)
    net = WhereWhatNetwork(n_types=len(names), random_state=config.seed, **config.network)
    epochs = []
    for epoch in range(1, config.epochs + 1):
        images, positions, types = where_what_stimuli(objects, train_bg, masks=use_masks, rng=rng)
        start = time.perf_counter()
        net.partial_fit(images, positions, types)
        train_seconds = time.perf_counter() - start
        start = time.perf_counter()
        scores = net.evaluate(*test)
        row = {"epoch": epoch, **scores, "train_seconds": train_seconds, "test_seconds": time.perf_counter() - start}
        epochs.append(row)
        if progress is not None:
            progress(epoch, row)
    metrics = {
        "config": asdict(config),
        "objects": names,
        "errors": error_analysis(net, test, names, test_sources, natural_image_names("test")),
        "backgrounds": {"train": natural_image_names("train"), "test": natural_image_names("test")},
        "n_test": int(len(test[0])),
        "epochs": epochs,
        "train_iterations_per_second": float(
            3 * len(images) * len(epochs) / sum(e["train_seconds"] for e in epochs)
        ),
        "n_parameters": int(sum(layer.bottom_up_.size + (0 if layer.top_down_ is None else layer.top_down_.size)
                                for layer in (net.v2_, net.pp_, net.it_, net.pm_, net.tm_))),
        "dissertation": DISSERTATION,
    }
    if config.baseline:
        if config.objects != "paper" or config.masks:
            raise ValueError("the CNN baseline runs on the paper task only (objects='paper', masks=False)")
        from cortexdev.experiments import wwn_baseline

        cnn = wwn_baseline.run(wwn_baseline.Config(epochs=config.epochs, seed=config.seed))
        metrics["baseline_cnn"] = {k: v for k, v in cnn.items() if k != "model"}
    return Result(config, net, names, metrics)


def error_analysis(net: WhereWhatNetwork, test, names, sources=None, background_names=None) -> dict:
    """Free viewing after the last epoch: recognition per type, and where the attended V2 neuron of each error was.

    An error whose attended neuron lies more than 2 px (Chebyshev) from the
    object is a false match elsewhere in the image: some neuron's weights fit
    a window of background and part of the object better than any neuron
    near the object fits the object. With ``sources`` (each test image's
    background photograph, an index into ``background_names``), recognition
    per background photograph too.
    """
    images, positions, types = test
    pred = net.predict(images)
    attended = np.column_stack(np.divmod(pred.v2_winners // net.v2_depth, net.n_positions))
    wrong = pred.types != types
    far = np.abs(attended - positions).max(axis=1) > 2
    error = np.linalg.norm(pred.positions - positions, axis=1)
    return {
        "recognition_per_type": {name: float(np.mean(pred.types[types == t] == t)) for t, name in enumerate(names)},
        "n_errors": int(wrong.sum()),
        "errors_attending_far": float(np.mean(far[wrong])) if wrong.any() else 0.0,
        "correct_attending_far": float(np.mean(far[~wrong])) if (~wrong).any() else 0.0,
        "errors_by_predicted_type": {name: int(np.sum(pred.types[wrong] == t)) for t, name in enumerate(names)},
        **({} if sources is None else {
            "recognition_per_background": {
                name: float(np.mean(~wrong[sources == k])) for k, name in enumerate(background_names) if np.any(sources == k)
            },
            "position_error_px_per_background": {
                name: float(np.mean(error[sources == k])) for k, name in enumerate(background_names) if np.any(sources == k)
            },
        }),
    }


def validate(config: Config = Config(), photographs: list[str] | None = None) -> dict:
    """Leave one training photograph out at a time: model selection that never sees the test photographs.

    For each training photograph in turn (``photographs``: their names, None
    for all seven), a network of ``config.network`` parameters trains for
    ``config.epochs`` epochs on the other training photographs and is tested,
    in the three modes, on every (object, position) pair pasted on the one
    left out. Per fold, one ``np.random.default_rng(config.seed)`` draws the
    fold's test stimuli and then each epoch's training stimuli, as in
    :func:`run`; the network's seed is ``config.seed`` too.

    Returns ``{"folds": {photograph: scores}, "mean": scores}``, scores as
    in :meth:`WhereWhatNetwork.evaluate`.
    """
    objects, masks, names = load_objects(config.objects, seed=config.seed)
    use_masks = masks if config.masks else None
    all_names = natural_image_names("train")
    photos = dict(zip(all_names, natural_images("train")))
    chosen = all_names if photographs is None else list(photographs)
    unknown = sorted(set(chosen) - set(all_names))
    if unknown or not chosen:
        raise ValueError(f"photographs must name training photographs ({', '.join(all_names)}), got {chosen!r}")
    folds = {}
    for name in chosen:
        rng = np.random.default_rng(config.seed)
        others = [photo for other, photo in photos.items() if other != name]
        held_out = where_what_stimuli(objects, [photos[name]], masks=use_masks, rng=rng)
        net = WhereWhatNetwork(n_types=len(names), random_state=config.seed, **config.network)
        for _ in range(config.epochs):
            net.partial_fit(*where_what_stimuli(objects, others, masks=use_masks, rng=rng))
        folds[name] = net.evaluate(*held_out)
    mean = {
        mode: {key: float(np.mean([f[mode][key] for f in folds.values()])) for key in scores}
        for mode, scores in next(iter(folds.values())).items()
    }
    return {"folds": folds, "mean": mean}


def run_variants(config: Config, epochs: int) -> dict[str, dict]:
    """Last-epoch scores of each literal variant (:data:`LITERAL_VARIANTS`), ``epochs`` epochs each."""
    scores = {}
    for name, change in LITERAL_VARIANTS.items():
        variant = Config(**{**asdict(config), "epochs": epochs, "network": {**config.network, **change}})
        scores[name] = run(variant).metrics["epochs"][-1]
    return scores


def write(result: Result, out_dir, variants: dict | None = None) -> dict[str, Path]:
    """Write metrics.json, the §5.8 figures, the network and report.md into ``out_dir``."""
    from cortexdev.wwn.figures import write_figures

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"metrics": out / "metrics.json", "network": out / "network.safetensors", "report": out / "report.md"}
    metrics = dict(result.metrics, variants=variants) if variants else result.metrics
    paths["metrics"].write_text(json.dumps(metrics, indent=2))
    io.save(result.network, paths["network"])
    paths.update(write_figures(result.network, result.metrics, out))
    paths["report"].write_text(report(result.metrics, variants))
    return paths


def report(m: dict, variants: dict | None = None) -> str:
    last = m["epochs"][-1]
    d = m["dissertation"]
    by3 = m["epochs"][min(2, len(m["epochs"]) - 1)]
    lines = [
        "# Where-What Network (§5.8)",
        "",
        f"Objects: {', '.join(m['objects'])} ({m['config']['objects']}); "
        f"masks: {m['config']['masks']}; training backgrounds: {', '.join(m['backgrounds']['train'])}; "
        f"test backgrounds (never seen in training): {', '.join(m['backgrounds']['test'])}; "
        f"{m['n_test']} test images per mode.",
        "",
        "| | dissertation (30 epochs) | this run, epoch %d | this run, epoch %d |" % (by3["epoch"], last["epoch"]),
        "|---|---|---|---|",
        f"| free viewing: recognition | {d['recognition']:.0%} | {by3['free']['recognition']:.1%} | {last['free']['recognition']:.1%} |",
        f"| free viewing: position error | {d['position_error_px']} px | {by3['free']['position_error_px']:.2f} px | {last['free']['position_error_px']:.2f} px |",
        f"| position given (PM imposed): recognition | — | {by3['position_given']['recognition']:.1%} | {last['position_given']['recognition']:.1%} |",
        f"| type given (TM imposed): position error | — | {by3['type_given']['position_error_px']:.2f} px | {last['type_given']['position_error_px']:.2f} px |",
        "",
        f"Training: {m['train_iterations_per_second']:.0f} network iterations per second "
        f"(3 per presentation); total {sum(e['train_seconds'] for e in m['epochs']):.1f} s training, "
        f"{sum(e['test_seconds'] for e in m['epochs']):.1f} s testing.",
        "",
        "Figures: `v2_bottom_up_depth*.png` (Figs. 5.10-5.12), `v2_crs_depth*.png` (Figs. 5.13-5.15), "
        "`pp_top_down.png`, `it_top_down.png` (Figs. 5.16-5.17), `class_maps.png` (Fig. 5.18), "
        "`entropy_maps.png` (Fig. 5.19), `pp_crs.png`, `it_crs.png` (Figs. 5.20-5.21), `performance.png` (Fig. 5.22).",
        "",
        "Stand-in data: the dissertation's objects (penguin, horse, car, person, table) and its Helsinki "
        "backgrounds are not bundled; the objects above are cut from photographs bundled with scikit-image, "
        "and the backgrounds are other bundled photographs.",
    ]
    errors = m.get("errors")
    if errors:
        per_type = ", ".join(f"{name} {rate:.1%}" for name, rate in errors["recognition_per_type"].items())
        predicted = ", ".join(f"{name} {count}" for name, count in errors["errors_by_predicted_type"].items() if count)
        lines += [
            "",
            f"## Where the errors are (free viewing, epoch {last['epoch']})",
            "",
            f"Recognition per type: {per_type}. Of the {errors['n_errors']} errors, "
            f"{errors['errors_attending_far']:.0%} attend a V2 neuron more than 2 px from the object "
            f"(correct answers: {errors['correct_attending_far']:.1%})"
            + (": a false match elsewhere, where some neuron's weights fit a window of background and part of the "
               "object better than any neuron near the object fits the object"
               if errors["errors_attending_far"] > 0.5 else
               "; most errors attend a neuron near the object whose weights stand for another type")
            + f". The wrong answers name: {predicted or 'none'}.",
        ]
        per_background = errors.get("recognition_per_background")
        if per_background:
            lines += [
                "",
                "Recognition and position error per test background: "
                + ", ".join(f"{name} {rate:.1%} / {errors['position_error_px_per_background'][name]:.2f} px"
                            for name, rate in per_background.items())
                + ".",
            ]
    cnn = m.get("baseline_cnn")
    if cnn:
        c3 = cnn["epochs"][min(2, len(cnn["epochs"]) - 1)]
        cl = cnn["epochs"][-1]
        lines += [
            "",
            "## Peer: a two-head CNN on the same stimuli, the same number of presentations",
            "",
            "| | WWN, epoch %d | CNN, epoch %d | WWN, epoch %d | CNN, epoch %d |" % (by3["epoch"], c3["epoch"], last["epoch"], cl["epoch"]),
            "|---|---|---|---|---|",
            f"| recognition | {by3['free']['recognition']:.1%} | {c3['free']['recognition']:.1%} | "
            f"{last['free']['recognition']:.1%} | {cl['free']['recognition']:.1%} |",
            f"| position error | {by3['free']['position_error_px']:.2f} px | {c3['free']['position_error_px']:.2f} px | "
            f"{last['free']['position_error_px']:.2f} px | {cl['free']['position_error_px']:.2f} px |",
            "",
            f"Parameters: WWN {m['n_parameters']:,} weights, CNN {cnn['n_parameters']:,}. Training time: WWN "
            f"{sum(e['train_seconds'] for e in m['epochs']):.1f} s, CNN {cnn['train_seconds']:.1f} s "
            "(one thread each). The CNN has no attention modes: it cannot be told where to look or what to find.",
        ]
    if variants:
        lines += [
            "",
            "## The choices a literal reading leaves open, and the five additions",
            "",
            "Free viewing after the epochs shown, each choice flipped alone from the defaults, then all together. "
            "Five defaults are not in the dissertation: recruitment of idle V2 neurons (`recruit_below`), "
            "recruitment of unfired PP/IT neurons for a position or type no winner stands for yet "
            "(`premotor_recruit_below`), a centre-surround stage in front of V2 standing for the LGN it omits "
            "(`surround_sigma`: V2 sees each image minus its Gaussian blur), a type gate under the pulvinar "
            "(`type_gate`: in training only V2 neurons of the imposed type may win) and a gain on PP's response in "
            "V2's top-down input (`pp_feedback_gain`). Their rows are the network without each.",
            "",
            "| variant | epochs | recognition | position error | position given: recognition | type given: error |",
            "|---|---|---|---|---|---|",
        ]
        n_variant = next(iter(variants.values()))["epoch"]
        rows = {"defaults (this run)": last}
        if n_variant < last["epoch"]:
            rows = {f"defaults, same run at epoch {n_variant}": m["epochs"][n_variant - 1], **rows}
        for name, v in {**rows, **variants}.items():
            lines.append(
                f"| {name} | {v['epoch']} | {v['free']['recognition']:.1%} | {v['free']['position_error_px']:.2f} px | "
                f"{v['position_given']['recognition']:.1%} | {v['type_given']['position_error_px']:.2f} px |"
            )
    return "\n".join(lines) + "\n"
