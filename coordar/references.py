"""``ReferenceSet``: posed reference views, with what the estimator derives from them alone made
once and kept between estimates.

A robot estimating the same object frame after frame (tracking, looking again from another
viewpoint, a control loop) passes the same references every time. Part of every estimate
depends on them alone: their zoom-in crops and what the network reads of them, their fused
surface with its shading-free colours and the depth each of them saw past, and, with one
reference, its virtual views. A ``ReferenceSet`` keeps all of that, so an estimate given one
does the query's work only::

    references = ReferenceSet(views)            # cheap: the work is done on first use
    for query in frames:
        result = estimator.estimate(query, references)

Every estimate made with a set is the one made with its views as a list. The set may be shared
by estimators of any settings: each derived thing is kept per the settings it depends on.
"""

from __future__ import annotations

from collections.abc import Sequence

from coordar.errors import InputError
from coordar.selection.config import SelectionConfig
from coordar.selection.surface import FusedSurface
from coordar.types import RGBDView
from coordar.views.crops import CroppedView, zoom_in


class ReferenceSet(Sequence):
    """Posed reference views and what is derived from them alone, each made when first asked.

    A sequence of its views (``len``, indexing, iteration), so anything that takes a list of
    references takes a set too. What it keeps is made from the views as they were when first
    needed: views changed in place afterwards need a new set.

    Args:
        views: one view or a sequence of them; each should carry its ``T_cam_obj`` (a view
            without one is kept in ``skipped`` and used for nothing).

    Attributes:
        views: the views as given (a tuple).
        usable: the indices of the views with a ``T_cam_obj``.
        skipped: ``{index: why}`` of the others.

    Raises:
        InputError: no views, or something that is not an :class:`~coordar.types.RGBDView`.
    """

    def __init__(self, views: RGBDView | Sequence[RGBDView]):
        views = (views,) if isinstance(views, RGBDView) else tuple(views)
        if not views:
            raise InputError("references: need at least one reference view")
        for i, view in enumerate(views):
            if not isinstance(view, RGBDView):
                raise InputError(
                    f"references[{i}]: expected an RGBDView, got {type(view).__name__}")
        self.views = views
        self.usable = [i for i, view in enumerate(views) if view.T_cam_obj is not None]
        self.skipped = {i: "no T_cam_obj (a reference needs its known object pose)"
                        for i, view in enumerate(views) if view.T_cam_obj is None}
        self._surfaces: dict[SelectionConfig, FusedSurface] = {}
        self._virtual: dict[tuple, list[RGBDView]] = {}
        self._crops: dict[tuple, CroppedView] = {}
        self._encoded: dict[tuple, tuple] = {}
        self._own_crops: dict[int, CroppedView] = {}
        self._own: dict[int, RGBDView] = {id(view): view for view in views}

    def __len__(self) -> int:
        return len(self.views)

    def __getitem__(self, index):
        return self.views[index]

    @property
    def posed(self) -> list[RGBDView]:
        """The usable views, in order."""
        return [self.views[i] for i in self.usable]

    def surface(self, config: SelectionConfig = SelectionConfig()) -> FusedSurface:
        """The :class:`~coordar.selection.surface.FusedSurface` of the usable views."""
        if config not in self._surfaces:
            self._surfaces[config] = FusedSurface(self.posed, config)
        return self._surfaces[config]

    def virtual(self, index: int, count: int, angle_deg: float) -> list[RGBDView]:
        """The virtual views of ``views[index]``
        (:func:`coordar.views.virtual.virtual_references` with these arguments)."""
        from coordar.views.virtual import virtual_references

        key = (index, int(count), float(angle_deg))
        if key not in self._virtual:
            turned = virtual_references(self.views[index], count, angle_deg)
            self._virtual[key] = turned
            self._own.update({id(view): view for view in turned})
        return self._virtual[key]

    def crop(self, view: RGBDView, resolution: int, padding: float) -> CroppedView:
        """``zoom_in(view, resolution, padding)``, kept when ``view`` is one of the set's views
        or their virtual views (any other view is cropped anew)."""
        if self._own.get(id(view)) is not view:
            return zoom_in(view, resolution, padding)
        key = (id(view), int(resolution), float(padding))
        if key not in self._crops:
            self._crops[key] = crop = zoom_in(view, resolution, padding)
            self._own_crops[id(crop)] = crop
        return self._crops[key]

    def encoded(self, net, crops: list[CroppedView]):
        """``net.encode_references(crops)`` (what the network reads of these references,
        whatever the query), kept per network when every crop is one the set made
        (:meth:`crop`); made anew otherwise. Kept from the network's weights as they were when
        first asked, like everything else here."""
        if not all(self._own_crops.get(id(crop)) is crop for crop in crops):
            return net.encode_references(crops)
        key = (id(net),) + tuple(map(id, crops))
        if key not in self._encoded or self._encoded[key][0] is not net:
            self._encoded[key] = (net, net.encode_references(crops))
        return self._encoded[key][1]
