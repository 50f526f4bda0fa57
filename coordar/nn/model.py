"""CoordARNet: the whole network, from cropped reference and query views to a query ROC map.

Pipeline (methods in this order):

1. :meth:`CoordARNet.encode`: the RGB encoder (shared) on both images in one pass; the ROC
   encoder on the reference ROC map + mask; with ``query_geometry`` the query-geometry encoder on
   the query's own normalised points + mask, merged with the query RGB tokens by a linear layer
   (off = the paper's RGB-only query); fusion blocks (self-attention over the query, cross-
   attention Q = query, K = reference RGB, V = reference ROC) -> fused features (B, 64, C).
2. :meth:`CoordARNet.forward` (training): masked-AR logits over the codebook (``head="tokens"``)
   or a continuous ROC + mask map (``head="regression"``, the "w/o tokenization" ablation).
3. :meth:`CoordARNet.predict_roc` (inference): generate the tokens with the chosen steps /
   schedule / order / sampling, decode them with the frozen tokenizer, return the ROC map in the
   reference's normalised frame with its mask and confidences. :meth:`CoordARNet.predict_views`
   does the same for cropped views, the references encoded apart from the queries
   (:meth:`CoordARNet.encode_references`), so that one encoding serves many queries.

Size presets are named constructors: :meth:`CoordARConfig.tiny` (tests), :meth:`CoordARConfig.small`
(the shipped model, 8.0 M trainable parameters plus the 3.3 M-parameter tokenizer).
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import torch
import torch.nn as nn

from coordar.errors import CheckpointError, InputError
from coordar.nn.encoders import Block, ViTEncoder
from coordar.nn.fusion import Fusion
from coordar.nn.inputs import (NetworkInputs, RocFrames, make_inputs, query_inputs,
                               reference_inputs, stack_views, to_tensor)
from coordar.nn.mar import MaskedARDecoder
from coordar.nn.tokenizer import TokenizerConfig, VQTokenizer

MODEL_KIND = "coordar"
HEADS = ("tokens", "regression")


@dataclass(frozen=True)
class CoordARConfig:
    """Sizes and switches of :class:`CoordARNet` (the tokenizer's own config is nested)."""

    width: int = 192
    heads: int = 3
    rgb_depth: int = 4
    roc_depth: int = 2
    geo_depth: int = 2
    fusion_depth: int = 4
    decoder_depth: int = 2
    mlp_ratio: float = 4.0
    query_geometry: bool = True
    head: str = "tokens"
    tokenizer: TokenizerConfig = field(default_factory=TokenizerConfig)

    @property
    def resolution(self) -> int:
        return self.tokenizer.resolution

    @property
    def num_tokens(self) -> int:
        return self.tokenizer.num_tokens

    def to_dict(self) -> dict:
        d = asdict(self)
        d["tokenizer"] = self.tokenizer.to_dict()
        return d

    @staticmethod
    def from_dict(d: dict) -> "CoordARConfig":
        d = dict(d)
        d["tokenizer"] = TokenizerConfig.from_dict(d["tokenizer"])
        return CoordARConfig(**d)

    @staticmethod
    def tiny(tokenizer: TokenizerConfig | None = None, **overrides) -> "CoordARConfig":
        """For tests: width 32, one block per stage."""
        cfg = CoordARConfig(width=32, heads=2, rgb_depth=1, roc_depth=1, geo_depth=1,
                            fusion_depth=1, decoder_depth=1, mlp_ratio=2.0,
                            tokenizer=tokenizer or TokenizerConfig.tiny())
        return replace(cfg, **overrides)

    @staticmethod
    def small(tokenizer: TokenizerConfig | None = None, **overrides) -> "CoordARConfig":
        """The shipped model: width 192, RGB 4 / ROC 2 / geometry 2 / fusion 4 / decoder 2."""
        cfg = CoordARConfig(tokenizer=tokenizer or TokenizerConfig.small())
        return replace(cfg, **overrides)


PRESETS = {"tiny": CoordARConfig.tiny, "small": CoordARConfig.small}


@dataclass
class RocPrediction:
    """What :meth:`CoordARNet.predict_roc` returns (numpy arrays for numpy inputs, tensors on
    the input device for tensor inputs).

    Attributes:
        roc: (B, R, R, 3) float32 predicted query ROC map in the reference's normalised frame
            ``S`` (0 where ``mask`` is False). ``S^-1`` (``ref_center``, ``ref_diameter``) maps
            it to reference-camera metres.
        mask: (B, R, R) bool, where the decoded map says "object".
        mask_prob: (B, R, R) float32 sigmoid of the decoded mask logit.
        pixel_confidence: (B, R, R) float32, the confidence of the token covering each pixel
            (1 for the regression head), times ``mask_prob``.
        token_ids: (B, g, g) int64 generated token ids (-1 for the regression head).
        token_confidence: (B, g, g) float32 probability of each generated token.
        ref_center: (B, 3) metres and ref_diameter: (B,) metres: the reference frame ``S`` the
            network used (``coordar.geometry.roc.RocFrame(center, diameter)``).
    """

    roc: object
    mask: object
    mask_prob: object
    pixel_confidence: object
    token_ids: object
    token_confidence: object
    ref_center: object
    ref_diameter: object

    def mean_token_confidence(self):
        """(B,) mean token probability, a per-pair confidence in [0, 1]."""
        return self.token_confidence.reshape(self.token_confidence.shape[0], -1).mean(1)


@dataclass
class ReferenceFeatures:
    """What the fusion reads of a batch of cropped references, whatever the query
    (:meth:`CoordARNet.encode_references`): made once, it serves every query.

    Attributes:
        rgb: (B, T, C) the RGB encoder's tokens of the reference images.
        roc: (B, T, C) the ROC encoder's tokens of their ROC maps + masks.
        frames: their normalisation ``S`` (what a map predicted against them is in).
    """

    rgb: torch.Tensor
    roc: torch.Tensor
    frames: RocFrames

    def __len__(self) -> int:
        return self.rgb.shape[0]


@contextmanager
def _evaluating(module: nn.Module):
    """``module`` in eval mode inside the block, its own mode restored after. A module already
    in eval mode is left alone: switching walks every submodule (about a millisecond a time,
    several times an estimate)."""
    if not any(m.training for m in module.modules()):
        yield
        return
    was_training = module.training
    module.eval()
    try:
        yield
    finally:
        module.train(was_training)


class RegressionDecoder(nn.Module):
    """Continuous ROC regression from the fused features (ablation "w/o tokenization"): the
    same number of transformer blocks as the AR decoder, then a linear patch head."""

    def __init__(self, width: int, depth: int, heads: int, num_tokens: int, patch: int,
                 mlp_ratio: float):
        super().__init__()
        self.patch, self.grid = patch, int(round(num_tokens ** 0.5))
        self.pos = nn.Parameter(torch.zeros(1, num_tokens, width))
        nn.init.trunc_normal_(self.pos, std=0.02)
        self.blocks = nn.ModuleList([Block(width, heads, mlp_ratio) for _ in range(depth)])
        self.ln = nn.LayerNorm(width)
        self.head = nn.Linear(width, patch * patch * 4)

    def forward(self, cond: torch.Tensor) -> torch.Tensor:
        """(B, T, C) -> (B, 4, R, R): three coordinates and a mask logit."""
        B, g, p = cond.shape[0], self.grid, self.patch
        x = cond + self.pos  # (B, T, C)
        for blk in self.blocks:
            x = blk(x)  # (B, T, C)
        x = self.head(self.ln(x)).float()  # (B, T, p*p*4)
        x = x.view(B, g, g, p, p, 4).permute(0, 5, 1, 3, 2, 4)  # (B, 4, g, p, g, p)
        x = x.reshape(B, 4, g * p, g * p)  # (B, 4, R, R)
        return torch.cat([x[:, :3] + 0.5, x[:, 3:]], dim=1)


def _init_weights(m: nn.Module) -> None:
    if isinstance(m, nn.Linear):
        nn.init.trunc_normal_(m.weight, std=0.02)
        if m.bias is not None:
            nn.init.zeros_(m.bias)
    elif isinstance(m, nn.LayerNorm):
        nn.init.ones_(m.weight)
        nn.init.zeros_(m.bias)


class CoordARNet(nn.Module):
    """The CoordAR network with its frozen tokenizer (see the module docstring)."""

    def __init__(self, config: CoordARConfig = CoordARConfig()):
        super().__init__()
        if config.head not in HEADS:
            raise ValueError(f"head: expected one of {HEADS}, got {config.head!r}")
        self.config = config
        C, T = config.width, config.num_tokens
        self.rgb_encoder = ViTEncoder(3, C, config.rgb_depth, config.heads, T, config.mlp_ratio)
        self.roc_encoder = ViTEncoder(4, C, config.roc_depth, config.heads, T, config.mlp_ratio)
        if config.query_geometry:
            self.geo_encoder = ViTEncoder(4, C, config.geo_depth, config.heads, T,
                                          config.mlp_ratio)
            self.query_merge = nn.Linear(2 * C, C)
        self.fusion = Fusion(C, config.fusion_depth, config.heads, T, config.mlp_ratio)
        tc = config.tokenizer
        if config.head == "tokens":
            self.decoder = MaskedARDecoder(C, config.decoder_depth, config.heads, T,
                                           tc.codebook_size, tc.code_dim, config.mlp_ratio)
        else:
            self.decoder = RegressionDecoder(C, config.decoder_depth, config.heads, T,
                                             tc.downsample, config.mlp_ratio)
        self.apply(_init_weights)
        self.tokenizer = VQTokenizer(tc)
        self.tokenizer.requires_grad_(False)
        self.tokenizer.eval()

    # --- bookkeeping -------------------------------------------------------------------
    def train(self, mode: bool = True) -> "CoordARNet":
        super().train(mode)
        self.tokenizer.eval()  # frozen: never updates its codebook
        return self

    def trainable_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def set_tokenizer(self, tokenizer: VQTokenizer) -> None:
        """Copy a trained tokenizer's weights in (configs must match)."""
        if tokenizer.config != self.config.tokenizer:
            raise CheckpointError("tokenizer: its config differs from the model's tokenizer config")
        self.tokenizer.load_state_dict(tokenizer.state_dict())

    # --- 1. encode ---------------------------------------------------------------------
    def encode(self, ref_rgb: torch.Tensor, ref_roc: torch.Tensor, qry_rgb: torch.Tensor,
               qry_geo: torch.Tensor) -> torch.Tensor:
        """Fused query features (B, T, C), position-aligned with the query token grid.

        Args:
            ref_rgb: (B, 3, R, R) normalised images. ref_roc: (B, 4, R, R) reference ROC + mask.
            qry_rgb: (Bq, 3, R, R) normalised images. qry_geo: (Bq, 4, R, R) query's own
            normalised points + mask (unused when ``query_geometry`` is off). ``Bq`` is ``B``
            (pair ``i`` is reference ``i`` with query ``i``) or 1: one query for every
            reference, encoded once.
        """
        B = ref_rgb.shape[0]
        rgb = self.rgb_encoder(torch.cat([ref_rgb, qry_rgb], dim=0))  # (B + Bq, T, C) shared
        query = self._query_tokens(rgb[B:], qry_geo)  # (Bq, T, C)
        return self.fuse(query, rgb[:B], self.roc_encoder(ref_roc))  # (B, T, C)

    def _query_tokens(self, f_qry_rgb: torch.Tensor, qry_geo: torch.Tensor) -> torch.Tensor:
        """(Bq, T, C) the query's tokens: its RGB tokens, merged with those of its own points
        when ``query_geometry`` is on."""
        if not self.config.query_geometry:
            return f_qry_rgb
        f_geo = self.geo_encoder(qry_geo)  # (Bq, T, C)
        return self.query_merge(torch.cat([f_qry_rgb, f_geo], dim=-1))  # (Bq, T, C)

    def fuse(self, query: torch.Tensor, f_ref_rgb: torch.Tensor, f_ref_roc: torch.Tensor
             ) -> torch.Tensor:
        """The fusion blocks: query tokens (Bq, T, C) with the references' RGB and ROC tokens
        (B, T, C) each -> fused features (B, T, C); ``Bq`` is ``B`` or 1 (one query for
        every reference)."""
        B, Bq = f_ref_rgb.shape[0], query.shape[0]
        if Bq not in (1, B):
            raise InputError(f"qry_rgb: expected a batch of 1 or {B} queries, got {Bq}")
        return self.fusion(query.expand(B, -1, -1), f_ref_rgb, f_ref_roc)  # (B, T, C)

    @torch.no_grad()
    def encode_references(self, references: list) -> ReferenceFeatures:
        """The references' half of :meth:`encode`, for any number of queries: cropped views
        (anything with ``rgb, depth, mask, K``, e.g. ``coordar.views.crops.CroppedView``) ->
        their :class:`ReferenceFeatures`, on the model's device, in eval mode."""
        r = stack_views(references, self.device)
        self._check_crops("references", r["rgb"])
        ref_rgb, ref_roc, frames = reference_inputs(r["rgb"], r["depth"], r["mask"], r["K"])
        with _evaluating(self):
            return ReferenceFeatures(self.rgb_encoder(ref_rgb), self.roc_encoder(ref_roc),
                                     frames)

    def _check_crops(self, name: str, rgb) -> None:
        R = self.config.resolution
        if np.shape(rgb)[1:] != (R, R, 3):
            raise InputError(f"{name}: expected (B, {R}, {R}, 3) crops, got "
                             f"{tuple(np.shape(rgb))}")

    # --- 2. training forward -----------------------------------------------------------
    def forward(self, ref_rgb: torch.Tensor, ref_roc: torch.Tensor, qry_rgb: torch.Tensor,
                qry_geo: torch.Tensor, ids: torch.Tensor | None = None,
                masked: torch.Tensor | None = None) -> torch.Tensor:
        """Training forward.

        Returns:
            ``head="tokens"``: (B, T, K) logits given target ``ids`` (B, T) with ``masked``
            (B, T) bool positions hidden. ``head="regression"``: (B, 4, R, R) coordinates +
            mask logit.
        """
        cond = self.encode(ref_rgb, ref_roc, qry_rgb, qry_geo)  # (B, T, C)
        if self.config.head == "regression":
            return self.decoder(cond)
        if ids is None or masked is None:
            raise InputError("ids, masked: required by the token head")
        return self.decoder(ids, masked, cond, self.tokenizer.codebook)  # (B, T, K)

    def forward_inputs(self, inputs: NetworkInputs, ids=None, masked=None) -> torch.Tensor:
        return self(inputs.ref_rgb, inputs.ref_roc, inputs.qry_rgb, inputs.qry_geo, ids, masked)

    # --- 3. inference ------------------------------------------------------------------
    @torch.no_grad()
    def predict_from_inputs(self, inputs: NetworkInputs, steps: int = 1,
                            schedule: str = "cosine", order: str = "random",
                            temperature: float = 0.0, seed: int = 0) -> RocPrediction:
        """:meth:`predict_roc` on prepared :class:`NetworkInputs`; returns tensors."""
        with _evaluating(self):
            cond = self.encode(inputs.ref_rgb, inputs.ref_roc, inputs.qry_rgb, inputs.qry_geo)
            return self._generate(cond, inputs.ref_frames, steps, schedule, order, temperature,
                                  seed)

    def _generate(self, cond: torch.Tensor, frames: RocFrames, steps: int = 1,
                  schedule: str = "cosine", order: str = "random", temperature: float = 0.0,
                  seed: int = 0) -> RocPrediction:
        """Fused features (B, T, C) -> the decoded maps (tensors) in the references' ``frames``."""
        B, g = cond.shape[0], self.config.tokenizer.grid
        R = self.config.resolution
        if self.config.head == "regression":
            out = self.decoder(cond)  # (B, 4, R, R)
            roc, mask_logit = out[:, :3], out[:, 3:]
            ids = torch.full((B, g, g), -1, dtype=torch.long, device=cond.device)
            tok_conf = torch.ones(B, g, g, device=cond.device)
        else:
            gen = torch.Generator(device=cond.device).manual_seed(int(seed))
            ids, probs = self.decoder.generate(
                cond, self.tokenizer.codebook, steps=steps, schedule=schedule, order=order,
                temperature=temperature, generator=gen)  # (B, T), (B, T)
            roc, mask_logit = self.tokenizer.decode_ids(ids)  # (B, 3, R, R), (B, 1, R, R)
            ids, tok_conf = ids.view(B, g, g), probs.view(B, g, g)
        mask_prob = torch.sigmoid(mask_logit.float())[:, 0]  # (B, R, R)
        mask = mask_prob > 0.5
        roc = roc.float().permute(0, 2, 3, 1) * mask[..., None]  # (B, R, R, 3)
        up = R // g
        pix = tok_conf.repeat_interleave(up, 1).repeat_interleave(up, 2)  # (B, R, R)
        return RocPrediction(roc=roc, mask=mask, mask_prob=mask_prob,
                             pixel_confidence=pix * mask_prob, token_ids=ids,
                             token_confidence=tok_conf.float(), ref_center=frames.center,
                             ref_diameter=frames.diameter)

    @torch.no_grad()
    def predict_roc(self, ref_rgb, ref_depth, ref_mask, ref_K, qry_rgb, qry_depth, qry_mask,
                    qry_K, steps: int = 1, schedule: str = "cosine", order: str = "random",
                    temperature: float = 0.0, seed: int = 0) -> RocPrediction:
        """Predict the query ROC maps of a batch of cropped reference/query pairs.

        Args:
            ref_rgb, qry_rgb: (B, R, R, 3) uint8 crops (background cleaned, as ``zoom_in`` does).
            ref_depth, qry_depth: (B, R, R) float32 metres, 0 = invalid.
            ref_mask, qry_mask: (B, R, R) bool.
            ref_K, qry_K: (B, 3, 3) crop intrinsics.
            The query's arrays may have a batch of 1 instead: one query for every reference.
            steps: generation passes, 1..64. schedule: ``cosine`` | ``linear``.
            order: ``random`` | ``raster`` | ``confidence``. temperature: 0 = argmax.
            seed: seeds the random order and sampling (same seed, same result).

        All numpy arrays or all tensors; tensors stay on their device (the model must be there),
        numpy inputs run on the model's device and give numpy outputs.

        Returns:
            :class:`RocPrediction`.
        """
        arrays = [ref_rgb, ref_depth, ref_mask, ref_K, qry_rgb, qry_depth, qry_mask, qry_K]
        as_numpy = not isinstance(ref_rgb, torch.Tensor)
        self._check_crops("ref_rgb", ref_rgb)
        self._check_crops("qry_rgb", qry_rgb)
        dev = self.device if as_numpy else ref_rgb.device
        t = [to_tensor(a if not as_numpy else np.asarray(a), dev) for a in arrays]
        inputs = make_inputs(*t)
        pred = self.predict_from_inputs(inputs, steps=steps, schedule=schedule, order=order,
                                        temperature=temperature, seed=seed)
        if as_numpy:
            for k, v in vars(pred).items():
                setattr(pred, k, v.detach().cpu().numpy())
        return pred

    @torch.no_grad()
    def encode_views(self, references: list | ReferenceFeatures, queries: list
                     ) -> tuple[torch.Tensor, RocFrames]:
        """:meth:`encode` for cropped views, in eval mode: fused features (B, T, C) of the pairs
        of :meth:`predict_views` and the references' frames ``S``."""
        refs = (references if isinstance(references, ReferenceFeatures)
                else self.encode_references(references))
        if len(queries) not in (1, len(refs)):
            raise InputError(f"references, queries: {len(refs)} vs {len(queries)} views "
                             "(one query per reference, or one for all)")
        q = stack_views(queries, self.device)
        self._check_crops("queries", q["rgb"])
        qry_rgb, qry_geo = query_inputs(q["rgb"], q["depth"], q["mask"], q["K"])
        with _evaluating(self):
            query = self._query_tokens(self.rgb_encoder(qry_rgb), qry_geo)  # (Bq, T, C)
            return self.fuse(query, refs.rgb, refs.roc), refs.frames

    @torch.no_grad()
    def predict_views(self, references: list | ReferenceFeatures, queries: list,
                      **kwargs) -> RocPrediction:
        """The ROC maps of cropped views (e.g. ``coordar.views.crops.CroppedView``, anything
        with ``rgb, depth, mask, K``), pair ``i`` = ``(references[i], queries[i])``, or one
        query for every reference (``queries`` of length 1, encoded once); numpy outputs.

        Args:
            references: the cropped references, or their :meth:`encode_references` (the same
                maps, without encoding them again).
            queries: the cropped queries.
            kwargs: ``steps``, ``schedule``, ``order``, ``temperature``, ``seed`` as for
                :meth:`predict_roc`.
        """
        cond, frames = self.encode_views(references, queries)
        with _evaluating(self):
            pred = self._generate(cond, frames, **kwargs)
        for k, v in vars(pred).items():
            setattr(pred, k, v.detach().cpu().numpy())
        return pred

    # --- checkpoints -------------------------------------------------------------------
    def checkpoint(self) -> tuple[dict[str, torch.Tensor], dict]:
        """``(tensors, config)`` of this model (tokenizer included)."""
        return dict(self.state_dict()), {"model": self.config.to_dict()}

    def with_head(self, head: str, query_geometry: bool | None = None) -> "CoordARNet":
        """A copy with the decoder head ``head`` (``HEADS``) and, when given, with or without the
        query-geometry encoder: the modules both have keep their weights, new ones start from
        their initialisation (a new head: a fresh decoder). Warm-starts the ablations from a
        trained token model: "w/o tokenization" (``head="regression"``) and the paper's RGB-only
        query (``query_geometry=False``, whose fusion then reads the query's RGB features
        alone)."""
        qg = self.config.query_geometry if query_geometry is None else bool(query_geometry)
        if head == self.config.head and qg == self.config.query_geometry:
            return self
        fresh = ("decoder.",) if head != self.config.head else ()
        geo = ("geo_encoder.", "query_merge.")
        return self._rebuilt(replace(self.config, head=head, query_geometry=qg), fresh=fresh,
                             added=fresh + (geo if qg and not self.config.query_geometry else ()),
                             dropped=geo if self.config.query_geometry and not qg else ())

    def with_fusion_depth(self, depth: int) -> "CoordARNet":
        """A copy with ``depth`` fusion blocks (at least this model's): the blocks it has keep
        their weights and the added ones follow them as identities (their attention and MLP
        output projections zero), so the copy computes what this model does until training
        moves them. Gives a trained model more capacity without starting over."""
        have = self.config.fusion_depth
        if depth < have:
            raise InputError(f"depth: expected at least the model's {have} fusion blocks, "
                             f"got {depth}")
        if depth == have:
            return self
        net = self._rebuilt(replace(self.config, fusion_depth=depth),
                            added=tuple(f"fusion.blocks.{i}." for i in range(have, depth)))
        for blk in net.fusion.blocks[have:]:
            for out in (blk.self_attn.proj, blk.cross_attn.proj, blk.mlp.fc2):
                nn.init.zeros_(out.weight)
                nn.init.zeros_(out.bias)
        return net

    def _rebuilt(self, config: CoordARConfig, fresh: tuple[str, ...] = (),
                 added: tuple[str, ...] = (), dropped: tuple[str, ...] = ()) -> "CoordARNet":
        """A model of ``config`` holding this one's weights, except those of the modules named
        (by key prefix) in ``fresh``; only ``added`` modules may lack weights and only
        ``dropped`` ones may be left over."""
        net = CoordARNet(config)
        kept = {k: v for k, v in self.state_dict().items() if not k.startswith(fresh)}
        missing, unexpected = net.load_state_dict(kept, strict=False)
        assert all(k.startswith(added) for k in missing) and all(
            k.startswith(dropped) for k in unexpected), (missing, unexpected)
        return net.to(self.device)

    def save(self, path: str | os.PathLike, half: bool = True, meta: dict | None = None) -> None:
        """Write ``path.safetensors`` + ``path.json`` (fp16 weights by default)."""
        from coordar.checkpoint import save_checkpoint

        tensors, config = self.checkpoint()
        save_checkpoint(path, tensors, kind=MODEL_KIND, config=config, meta=meta, half=half)

    @staticmethod
    def from_checkpoint(path: str | os.PathLike, device: torch.device | str = "cpu"
                        ) -> "CoordARNet":
        """Load a checkpoint written by :meth:`save` or by ``coordar train estimator`` (a run's
        ``model``); eval mode, fp32.

        Raises:
            CheckpointError: missing, truncated or mismatched files, naming the file.
        """
        from coordar.checkpoint import (
            checkpoint_paths, load_checkpoint_config, load_checkpoint_tensors, load_state_into,
        )

        header = load_checkpoint_config(path, kind=MODEL_KIND)
        try:
            cfg = CoordARConfig.from_dict(header["config"]["model"])
        except (KeyError, TypeError) as exc:
            raise CheckpointError(f"{checkpoint_paths(path)[1]}: bad model config ({exc})") from None
        net = CoordARNet(cfg)
        load_state_into(net, load_checkpoint_tensors(path), checkpoint_paths(path)[0])
        return net.to(device).eval()


__all__ = ["CoordARConfig", "CoordARNet", "RocPrediction", "PRESETS", "MODEL_KIND",
           "RocFrames"]
