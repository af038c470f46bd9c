"""The second pass over a dive: referenced frames that disagree with their neighbours are dropped, and the
frames left unreferenced near a referenced one are retried under the tracking prior."""

from __future__ import annotations


import numpy as np

from auvpost.referencing.config import ReferenceConfig
from auvpost.referencing.frame import FrameResult
from auvpost.referencing.priors import Prior, carried_sigma, tracking_prior
from auvpost.referencing.sets import CpSet

def tracking_priors(results: dict[float, FrameResult], objects: dict[str, CpSet], rc: ReferenceConfig
                     ) -> dict[float, dict[str, Prior]]:
    """For each unreferenced frame, the tracking prior of every object referenced within the tracking window: from
    the referenced frame that gives the tightest prior (its own σ with the drift since), not merely the nearest; a
    poorly fixed pose carried over as if exact is how a wrong pose spreads to its neighbours."""
    anchors = {oid: [r for r in results.values() if r.pose is not None and r.object_id == oid] for oid in objects}
    retry = {}
    for t, r in results.items():
        if r.pose is not None:
            continue
        priors = {}
        for oid, refs in anchors.items():
            near = sorted((a for a in refs if abs(a.t - t) <= rc.tracking_window), key=lambda a: abs(a.t - t))
            if near:
                appearance: dict = {}
                for a in reversed(near):  # each CP as the nearest frame that identified it saw it
                    appearance.update(a.appearance)
                priors[oid] = min((tracking_prior(a.world_from_object, t - a.t, a.position_sigma, rc, appearance)
                                   for a in near), key=lambda p: p.sigma)
        if priors:
            retry[t] = priors
    return retry


def reject_inconsistent(results: dict[float, FrameResult], rc: ReferenceConfig) -> None:
    """A referenced frame whose camera position in the object frame disagrees with where the other referenced
    frames within the tracking window (at least two) put it — their implied object poses applied to this frame's
    navigation — identified clutter: it is unreferenced, to be retried under the tracking prior. Each disagreement
    is measured in its own σ (both frames' σ and the navigation's drift over the time between them); the frame
    disagrees when the median of them exceeds prior_k."""
    done = [r for r in results.values() if r.pose is not None]
    implied = {id(r): np.linalg.inv(r.world_from_object) for r in done}
    bad = []
    for r in done:
        others = [o for o in done if o is not r and o.object_id == r.object_id
                  and abs(o.t - r.t) <= rc.tracking_window]
        if len(others) < 2:
            continue
        z = [np.linalg.norm(r.pose.t - (implied[id(o)] @ r.world_from_rect)[:3, 3])
             / np.hypot(r.position_sigma, carried_sigma(o.position_sigma, o.t - r.t, rc))
             for o in others]
        if np.median(z) > rc.prior_k:
            bad.append(r)
    for r in bad:
        r.pose, r.object_from_body, r.identified = None, None, {}
        r.reason = "its pose disagrees with the neighbouring referenced frames"
