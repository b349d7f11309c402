"""
The Foxglove layout of the live view, built with ``foxglove.layouts``.

``config/foxglove_layout.json`` is this module's output (a test keeps them equal)::

    python -m gantry_experiments.live.layout > config/foxglove_layout.json

Tab "Trial": the paper's picture of the latest finished trial, from the derived channels
(:mod:`gantry_experiments.live.channels`): the X-Y path, e_x, e_y and e_d, u and s of each
axis against t, and the Table II indices against the iteration. Tab "Samples": what the
live view forwards per sample and what a trial's bag holds, under the same topic names:
the path of the carriages (x1 against y), positions, u and s from the diagnostics, the
trial status and summary. Tab "Stage 3D": the gantry in Foxglove's 3D panel, from
/gantry/scene (:mod:`gantry_experiments.live.scene`): rails, carriages, cross-arm, the tool's
path so far and its reference, live and in an exported trial.
"""

from __future__ import annotations

import json
import sys

import foxglove.layouts as fl

from gantry_common import interface as api
from gantry_experiments.live.channels import LIVE_TABLE2, LIVE_TRIAL
from gantry_experiments.live.scene import FRAME_ID, SCENE

TABLE2_PLOTTED = ('rmse', 'maxae', 'rmse_ex', 'maxae_ex', 'rmse_ey', 'maxae_ey')
"""The accuracy indices drawn against the iteration (the table shows every one)."""


def _trial_plot(title: str, fields: dict[str, str], x: str = 't',
                locked: bool = False) -> fl.PlotPanel:
    """Return a plot of arrays of the latest /gantry/live/trial message against ``x``."""
    series = [fl.PlotSeries(value=f'{LIVE_TRIAL}.{name}[:]', label=label,
                            x_value_path=f'{LIVE_TRIAL}.{x}[:]', time_range='latest')
              for name, label in fields.items()]
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=series, x_axis_val='custom', time_range='latest', show_legend=True,
        x_axis_path=fl.PlotXAxisPath(value=f'{LIVE_TRIAL}.{x}[:]', enabled=True),
        x_axis_label='x (m)' if locked else 't (s)',
        axis_scales_mode='lockedScales' if locked else None))


def _sample_plot(title: str, fields: dict[str, str], y_label: str) -> fl.PlotPanel:
    """Return a plot of per-sample message paths against their header stamps."""
    series = [fl.PlotSeries(value=path, label=label, timestamp_method='headerStamp')
              for path, label in fields.items()]
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=series, x_axis_val='timestamp', show_legend=True, y_axis_label=y_label))


def _row(*panels) -> fl.SplitContainer:
    return fl.SplitContainer(direction='row',
                             items=[fl.SplitItem(content=p) for p in panels])


def _column(*rows) -> fl.SplitContainer:
    return fl.SplitContainer(direction='column',
                             items=[fl.SplitItem(content=r) for r in rows])


def trial_tab() -> fl.TabItem:
    """Return the tab of the latest finished trial (live only)."""
    path = _trial_plot('X-Y path of the latest trial', {'y': 'y'}, x='x', locked=True)
    errors = _trial_plot('Errors e_x, e_y, e_d (m)', {'e_x': 'e_x', 'e_y': 'e_y', 'e_d': 'e_d'})
    u = _trial_plot('u per axis (A)', {f'u_{a}': f'u {a}' for a in api.AXES})
    s = _trial_plot('s per axis (m/s)', {f's_{a}': f's {a}' for a in api.AXES})
    indices = fl.PlotPanel(title='Table II indices per iteration (m)', config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f'{LIVE_TABLE2}.{key}', label=key,
                             x_value_path=f'{LIVE_TABLE2}.iteration', time_range='all')
               for key in TABLE2_PLOTTED],
        x_axis_val='custom', time_range='all', show_legend=True, x_axis_label='iteration',
        x_axis_path=fl.PlotXAxisPath(value=f'{LIVE_TABLE2}.iteration', enabled=True)))
    table = fl.TablePanel(title='Table II, latest iteration',
                          config=fl.TableConfig(topic_path=LIVE_TABLE2))
    return fl.TabItem(title='Trial', content=_column(
        _row(path, errors), _row(u, s), _row(indices, table)))


def samples_tab() -> fl.TabItem:
    """Return the tab of the per-sample topics: live, and in a trial's bag."""
    state = api.JOINT_STATES
    path = fl.PlotPanel(title='Carriage path: x1 against y', config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f'{state}.position[2]', label='y',
                             x_value_path=f'{state}.position[0]', time_range='all')],
        x_axis_val='custom', time_range='all', axis_scales_mode='lockedScales',
        x_axis_path=fl.PlotXAxisPath(value=f'{state}.position[0]', enabled=True),
        x_axis_label='x1 (m)'))
    positions = _sample_plot('Positions (m)', {f'{state}.position[{j}]': a
                                               for j, a in enumerate(api.AXES)}, 'm')
    # AxisDiagnostics: each of the law's internals is a field of its own.
    u = _sample_plot('u per axis (A), from the diagnostics', {
        f'{api.diagnostics_topic(a)}.u': f'u {a}' for a in api.AXES}, 'A')
    s = _sample_plot('s per axis (m/s), from the diagnostics', {
        f'{api.diagnostics_topic(a)}.s': f's {a}' for a in api.AXES}, 'm/s')
    status = fl.RawMessagesPanel(title='Trial status',
                                 config=fl.RawMessagesConfig(topic_path=api.TRIAL_STATUS))
    summary = fl.RawMessagesPanel(title='Trial summary (JSON)', config=fl.RawMessagesConfig(
        topic_path=f'{api.TRIAL_SUMMARY}.data'))
    return fl.TabItem(title='Samples', content=_column(
        _row(path, positions), _row(u, s), _row(status, summary)))


def stage_tab() -> fl.TabItem:
    """Return the tab of the stage in 3D (/gantry/scene), seen from above the reference path."""
    view = fl.ThreeDeePanel(title='The stage in 3D', config=fl.ThreeDeeConfig(
        topics={SCENE: fl.BaseRendererRosMarkerTopicSettings(visible=True)},
        follow_tf=FRAME_ID, follow_mode='follow-none',
        camera_state=fl.ThreeDeeCameraState(distance=1.6, perspective=True, phi=50.0,
                                            theta_offset=-30.0, target=(0.05, 0.0, 0.0))))
    return fl.TabItem(title='Stage 3D', content=view)


def build_layout() -> dict:
    """Return the layout as the JSON object that Foxglove imports."""
    layout = fl.Layout(content=fl.TabContainer(tabs=[trial_tab(), samples_tab(), stage_tab()]))
    return json.loads(layout.to_json())


def layout_text() -> str:
    """Return the layout file's text."""
    return json.dumps(build_layout(), indent=2) + '\n'


if __name__ == '__main__':
    sys.stdout.write(layout_text())
