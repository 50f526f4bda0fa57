"""What the estimator does to whole views around the network (no simulator needed).

Modules:
    crops    :func:`zoom_in`: a view resampled into the network's square zoom-in crop
             (:class:`CroppedView`, intrinsics updated exactly): pipeline step 1.
    virtual  :func:`virtual_references`: a posed reference re-rendered from viewpoints turned
             about the object, and rolled exactly about its viewing direction
             (:func:`rolled_view`), each an extra posed reference for the network (more
             hypotheses from a single reference).
"""
