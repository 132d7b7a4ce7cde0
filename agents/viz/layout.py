"""The Foxglove layout shipped as docs/foxglove-layout.json, built with the SDK's layout API.

A 3D panel in the ``enu`` frame (poses, paths, UAV cuboids and ellipsoids, fixes, scans,
the static scene), a plot of the UAV's errors against the simulator's truth with its
3D one-sigma, a plot of its one-sigma position per axis and the fixes' test ratios, and the
aiding log (mode changes and rejected fixes). ``python -m agents.viz.layout UAV_ID...``
prints it for other UAV ids (default ``uav1``).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

import foxglove.layouts as fl

__all__ = ["layout"]


def _series(value: str, label: str) -> fl.PlotSeries:
    return fl.PlotSeries(value=value, label=label, enabled=True, timestamp_method="receiveTime")


def layout(uav_ids: Sequence[str] = ("uav1",)) -> fl.Layout:
    """The layout for these UAVs (topics of `agents.viz.observer`)."""
    topics = {"/uavs": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
              "/fixes": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
              "/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True)}
    for u in uav_ids:
        topics[f"/{u}/path"] = fl.BaseRendererPosesTopicSettings(visible=True)
        topics[f"/{u}/truth/path"] = fl.BaseRendererPosesTopicSettings(visible=True)
    three_d = fl.ThreeDeePanel(title="swarm (ENU)", config=fl.ThreeDeeConfig(
        follow_tf="enu", topics=topics, layers={"grid": fl.BaseRendererGridLayerSettings()}))
    errors = fl.PlotPanel(title="error vs truth and 1σ, m", config=fl.PlotConfig(
        show_legend=True, x_axis_val="timestamp",
        paths=[s for u in uav_ids for s in (
            _series(f"/{u}/error.err_3d_m", f"{u} 3D error"),
            _series(f"/{u}/error.err_h_m", f"{u} horizontal error"),
            _series(f"/{u}/error.std_3d_m", f"{u} 1σ 3D"))]))
    sigma = fl.PlotPanel(title="1σ per axis, m; test ratio", config=fl.PlotConfig(
        show_legend=True, x_axis_val="timestamp",
        paths=[s for u in uav_ids for s in (
            _series(f"/{u}/sigma.std_n_m", f"{u} σN"), _series(f"/{u}/sigma.std_e_m", f"{u} σE"),
            _series(f"/{u}/sigma.std_d_m", f"{u} σD"),
            _series(f"/{u}/fusion.test_ratio", f"{u} fix test ratio"))]))
    log = fl.LogPanel(title="aiding log", config=fl.LogConfig(topic_to_render="/log"))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=1, content=errors), fl.SplitItem(proportion=1, content=sigma),
        fl.SplitItem(proportion=1, content=log)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=2, content=right)]))


if __name__ == "__main__":
    print(json.dumps(json.loads(layout(sys.argv[1:] or ("uav1",)).to_json()), indent=2,
                     ensure_ascii=False))
