"""Reading a neural state-space model document back (:meth:`NeuralSSFitted.save` writes it): every field checked,
the sha256 checksum required, shapes checked against the declared sizes; pure JSON, no pickle."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from workbench.core.io import document_checksum
from workbench.core.results import TrainingReport
from workbench.core.scales import ChannelScales
from workbench.neural.activations import check as check_activation
from workbench.neural.network import DTYPE, Encoder, StateSpaceNet
from workbench.neural.standardisation import Standardisation

if TYPE_CHECKING:
    from workbench.neural.fitted import NeuralSSFitted

#: the model document's ``kind`` and format version
MODEL_KIND = "NeuralSS"
MODEL_VERSION = 1


def _int(d: Mapping[str, Any], key: str, low: int) -> int:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ValueError(f"{key} must be an integer >= {low}, got {v!r}")
    return v


def _load_state(module: torch.nn.Module, state: Any, what: str) -> None:
    """Copy ``state`` (name -> nested lists) into ``module``, every shape and value checked."""
    if not isinstance(state, Mapping):
        raise ValueError(f"parameters.{what} must be a mapping")
    own = module.state_dict()
    if set(state) != set(own):
        raise ValueError(f"parameters.{what} holds {sorted(state)}, expected {sorted(own)}")
    new = {}
    for k, ref in own.items():
        try:
            a = np.asarray(state[k], dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"parameters.{what}.{k} is not an array of numbers") from None
        if a.shape != tuple(ref.shape) or not np.all(np.isfinite(a)):
            raise ValueError(
                f"parameters.{what}.{k} has shape {a.shape} (expected {tuple(ref.shape)}) or non-finite values"
            )
        new[k] = torch.as_tensor(a, dtype=DTYPE)
    module.load_state_dict(new)


def _standardisation(d: Any, n_u: int) -> Standardisation:
    if not isinstance(d, Mapping):
        raise ValueError("standardisation must be a mapping")
    um, us = np.asarray(d.get("u_mean"), dtype=float), np.asarray(d.get("u_std"), dtype=float)
    ym, ys = d.get("y_mean"), d.get("y_std")
    if um.shape != (n_u,) or us.shape != (n_u,) or not np.all(us > 0) or not np.all(np.isfinite(um)):
        raise ValueError(f"standardisation: u_mean and u_std must hold {n_u} finite values, u_std positive")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in (ym, ys)) or ys <= 0:
        raise ValueError(
            f"standardisation: y_mean and y_std must be finite numbers, y_std positive, got {ym!r}, {ys!r}"
        )
    return Standardisation(um, us, float(ym), float(ys))


def from_document(d: Any, cls: type[NeuralSSFitted]) -> NeuralSSFitted:
    """The model (an instance of ``cls``, :class:`~workbench.neural.fitted.NeuralSSFitted`) of a document written by
    :meth:`NeuralSSFitted.document` (ValueError naming the bad field)."""
    if not isinstance(d, Mapping) or d.get("kind") != MODEL_KIND:
        raise ValueError(f"not a {MODEL_KIND} document (kind={d.get('kind') if isinstance(d, Mapping) else None!r})")
    if d.get("version") != MODEL_VERSION:
        raise ValueError(f"unsupported {MODEL_KIND} version {d.get('version')!r}; this build reads {MODEL_VERSION}")
    if "checksum" not in d:
        raise ValueError("carries no checksum: refused")
    if document_checksum(d) != d["checksum"]:
        raise ValueError("does not match its checksum (corrupted or edited)")
    names, output = d.get("input_names"), d.get("output_name")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names) or not isinstance(output, str):
        raise ValueError("input_names must be a list of names and output_name a name")
    nx, hidden = _int(d, "n_states", 1), _int(d, "hidden", 0)
    # files written before the choice: tanh in both
    act_f, act_h = (check_activation(d.get(k, "tanh"), k) for k in ("activation_f", "activation_h"))
    e = d.get("encoder") if isinstance(d.get("encoder"), Mapping) else {}
    na, nb, eh = _int(e, "na", 1), _int(e, "nb", 1), _int(e, "hidden", 0)
    m = len(names)
    net = StateSpaceNet(
        torch.zeros(nx, nx),
        torch.zeros(nx, m),
        torch.zeros(1, nx),
        torch.zeros(1, m),
        hidden,
        activation_f=act_f,
        activation_h=act_h,
    )  # filled below
    enc = Encoder(na, nb, m, nx, eh)
    params = d.get("parameters")
    if not isinstance(params, Mapping):
        raise ValueError("the document holds no parameters")
    _load_state(net, params.get("model"), "model")
    _load_state(enc, params.get("encoder"), "encoder")
    tr = d.get("training")
    yr = d.get("y_range")
    if not isinstance(yr, list) or len(yr) != 2:
        raise ValueError(f"y_range must be [low, high], got {yr!r}")
    return cls(
        net=net,
        encoder=enc,
        scaler=_standardisation(d.get("standardisation"), m),
        input_names=names,
        output_name=output,
        y_range=(float(yr[0]), float(yr[1])),
        hyper=d.get("hyper"),
        name=d.get("name", "neural_ss"),
        linear=d.get("linear"),
        loss_history={k: np.asarray(v) for k, v in (d.get("loss_history") or {}).items()},
        training=TrainingReport(**tr) if tr else None,
        scales=ChannelScales.from_dict(d.get("scaling"), names, output),
    )
