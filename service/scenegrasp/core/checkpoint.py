"""Network weights and their model cards: one ``NAME.pt`` state dict with ``NAME.json`` beside
it (the card: the architecture's arguments, the training configuration and its results). The
shipped networks live in ``weights/`` next to this module; every card also has a human-readable
``NAME.md``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import torch
from torch import nn

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"


def save(model: nn.Module, path: Path, card: dict) -> None:
    """Weights at ``path`` (.pt) and ``card`` beside it (.json)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), path)
    path.with_suffix(".json").write_text(json.dumps(card, indent=1))


def load(path: Path, build: Callable[[dict], nn.Module], device: str, train_command: str) -> tuple[nn.Module, dict]:
    """The network at ``path`` built by ``build(card)``, in eval mode on ``device``, with its card;
    FileNotFoundError names ``train_command`` when the weights are missing."""
    if not path.exists():
        raise FileNotFoundError(f"no weights at {path}: train them with `{train_command}`")
    card_path = path.with_suffix(".json")
    card = json.loads(card_path.read_text()) if card_path.exists() else {}
    model = build(card)
    model.load_state_dict(torch.load(path, map_location=device, weights_only=True))
    return model.to(device).eval(), card


def resolve(name_or_path: str | Path, prefix: str = "") -> Path:
    """A shipped network's name (``WEIGHTS_DIR / prefix + name + ".pt"``) or a path to a .pt file."""
    path = Path(name_or_path)
    return WEIGHTS_DIR / f"{prefix}{name_or_path}.pt" if not path.suffix else path
