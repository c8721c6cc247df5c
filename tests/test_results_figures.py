"""The data behind each figure, from synthetic logs with known values."""

import numpy as np
import pytest

from slimebot.results.curves import Curve, on_grid, rolling_mean, seed_band, values_at
from slimebot.results.figure_data import FigureData, Skipped
from slimebot.results.experiments import INCREMENTAL, TEAM_3D
from slimebot.results.figures import (EXPERIMENT_FIGURES, THESIS_DELTAS, THESIS_ETAS, THESIS_FIGURES, FigureOptions, build_figures,
                             figure_order, thesis_figure)
from slimebot.results.loaders import load_sweep
from slimebot.results.synthetic import job_config, scripted_run, write_job


def _by_stem(items):
    return {item.stem: item for item in items}


def test_rolling_mean_grid_and_band_arithmetic():
    curve = rolling_mean(np.array([10, 20, 30, 40]), np.array([1.0, 3.0, 5.0, 7.0]), window=2)
    assert curve.y.tolist() == [1.0, 2.0, 4.0, 6.0]
    grid = np.array([5, 10, 25, 40, 45])
    assert np.array_equal(on_grid(curve, grid), [np.nan, 1.0, 2.0, 6.0, np.nan], equal_nan=True)
    band = seed_band([Curve(np.array([10]), np.array([2.0])), Curve(np.array([10]), np.array([4.0]))], np.array([10]))
    assert band.mean.tolist() == [3.0] and band.std.tolist() == [pytest.approx(np.sqrt(2.0))] and band.n.tolist() == [2]
    assert band.low.tolist() == [2.0] and band.high.tolist() == [4.0]   # the bootstrap interval of the mean
    assert values_at(curve, np.array([25, 5, 50])).tolist() == [3.0, 1.0, 6.0]   # on the drawn line
    with pytest.raises(ValueError, match="window"):
        rolling_mean(np.array([1]), np.array([1.0]), window=0)


@pytest.fixture(scope="module")
def incremental_sweep(tmp_path_factory):
    """delta 500 x eta {1, 4} x 2 seeds: seed 0 plays episodes of 600 steps, seed 1 of 1000."""
    sweep = tmp_path_factory.mktemp("res") / "inc"
    budget = 30_000
    for eta in (1, 4):
        for seed, length in ((0, 600), (1, 1000)):
            n = budget // length
            increments = [(6000, 0.0, float(eta)), (12000, float(eta), float(2 * eta))] if seed == 0 else [(9000, 0.0, float(eta))]
            evals = [(s, 0.0, float(length)) for s in range(3000, budget + 1, 3000)]
            config = job_config(delta=500, eta=eta, seed=seed, total_steps=budget, checkpoint_every=10_000)
            write_job(sweep / f"delta500-eta{eta}-seed{seed}", config,
                      scripted_run([length] * n, evals=evals, increments=increments))
    return load_sweep(sweep, workers=1)


def test_incremental_panels_are_the_mean_and_std_over_seeds(incremental_sweep):
    figures = _by_stem(build_figures(incremental_sweep, FigureOptions(window=5, band="std")))
    fig = figures["fig-8.08"]
    assert isinstance(fig, FigureData) and [p.title[:3] for p in fig.panels] == ["(a)", "(b)"]
    series = fig.panels[0].series[0]
    # both seeds have a value from step 1000 on; before that only seed 0 (first episode at 600)
    both = series.x >= 1000
    assert np.allclose(series.y[both & (series.x <= 30_000)], 800.0)
    low, high = series.band
    assert np.allclose((high - series.y)[both], np.sqrt(2 * 200.0 ** 2)) and series.band_label == "\u00b11 std over seeds"
    default = _by_stem(build_figures(incremental_sweep, FigureOptions(window=5)))["fig-8.08"].panels[0].series[0]
    assert "bootstrap" in default.band_label and np.all(default.band[1][both] - default.y[both] <= np.sqrt(2 * 200.0 ** 2))
    assert "2 seeds" in series.label and fig.panels[0].hlines[0][0] == 500.0
    assert sorted(fig.jobs) == sorted(incremental_sweep.jobs["job_id"])
    compare = figures["fig-8.09"]
    assert [s.label.split(" (")[0] for s in compare.panels[0].series] == ["eta = 1", "eta = 4"]
    assert compare.panels[0].series[0].band is None


def test_per_seed_panels_mark_each_increment_with_a_diamond(incremental_sweep):
    figures = _by_stem(build_figures(incremental_sweep, FigureOptions(window=5)))
    b1 = figures["fig-B.01"]
    assert [p.title.split(":")[0] for p in b1.panels] == ["seed 0", "seed 1"]
    seed0 = b1.panels[0]
    assert seed0.markers[0].x.tolist() == [6000, 12000]
    assert seed0.markers[0].y.tolist() == [600.0, 600.0]          # on the curve at those steps
    assert "final depth 2 (2 increments)" in seed0.title
    assert np.allclose(seed0.series[0].y, 600.0) and seed0.series[0].x[0] == 600
    assert figures["fig-B.02"].panels[1].markers[0].x.tolist() == [9000]
    # Fig. 8.7: the seed with the higher final depth first
    single = figures["fig-8.07"]
    assert [p.title.split(",")[0] for p in single.panels] == ["(a) fastest seed: seed 0", "(b) slowest seed: seed 1"]


def test_evaluation_means_can_be_drawn_instead_or_as_well(incremental_sweep):
    figures = _by_stem(build_figures(incremental_sweep, FigureOptions(length="eval")))
    seed1 = figures["fig-B.01"].panels[1].series[0]
    assert seed1.x.tolist() == list(range(3000, 30_001, 3000)) and np.allclose(seed1.y, 1000.0)
    both = _by_stem(build_figures(incremental_sweep, FigureOptions(length="both")))["fig-B.01"].panels[0]
    assert [s.dashed for s in both.series] == [False, True]
    assert "training" in both.series[0].label and "evaluation" in both.series[1].label
    with pytest.raises(ValueError, match="train, eval, both"):
        FigureOptions(length="median")


def test_figures_the_logs_cannot_support_are_skipped_with_a_reason(incremental_sweep):
    figures = _by_stem(build_figures(incremental_sweep))
    assert isinstance(figures["fig-8.10"], Skipped) and "curriculum.delta = 800" in figures["fig-8.10"].reason
    assert isinstance(figures["fig-B.03"], Skipped) and "curriculum.eta = 12" in figures["fig-B.03"].reason
    assert isinstance(figures["fig-8.02"], Skipped) and "stationary" in figures["fig-8.02"].reason
    assert isinstance(figures["fig-8.16"], Skipped) and "2v2" in figures["fig-8.16"].reason
    numbers = {item.number for item in figures.values()}
    expected = {f"8.{n}" for n in (2, 4, 6, *range(7, 16), 16, 17, 19, 20, 21, 22, 24, 25)} | {f"B.{n}" for n in range(1, 13)}
    assert expected <= numbers        # every thesis figure is either made or explained


def test_team_figures_draw_each_teammate(tmp_path):
    sweep = tmp_path / "team"
    for reward, contacts in (("common", [2.0, 8.0]), ("shaped", [5.0, 5.0])):
        config = job_config(mode="2v2", reward=reward, stuck=True, total_steps=4000, checkpoint_every=2000)
        write_job(sweep / reward, config, scripted_run([400] * 10, agents=2, contacts=[contacts] * 10,
                                                       reward=[[1.0, -1.0]] * 10, region_steps=[[3.0, 0.0]] * 10))
    figures = _by_stem(build_figures(load_sweep(sweep, workers=1)))
    contacts_panel = figures["fig-8.17"].panels[0]
    assert [s.label for s in contacts_panel.series] == ["teammate-1 (front)", "teammate-2 (back)"]
    assert np.allclose(contacts_panel.series[0].y, 2.0) and np.allclose(contacts_panel.series[1].y, 8.0)
    assert np.allclose(figures["fig-8.20"].panels[1].series[0].y, 3.0)       # region steps, shaped
    assert np.allclose(figures["fig-8.19"].panels[1].series[1].y, -1.0)      # reward of teammate-2
    assert np.allclose(figures["fig-8.16"].panels[0].series[0].y, 400.0)     # team episode length
    assert isinstance(figures["fig-8.21"], Skipped)


def test_team_contacts_over_seeds_are_aligned_by_each_seeds_dominant_teammate(tmp_path):
    sweep = tmp_path / "team"
    for seed, contacts in ((0, [36.0, 20.0]), (1, [15.0, 41.0])):   # the busy seat differs between seeds
        config = job_config(mode="2v2", reward="common", stuck=True, seed=seed, total_steps=4000, checkpoint_every=2000)
        write_job(sweep / f"seed{seed}", config, scripted_run([400] * 10, agents=2, contacts=[contacts] * 10,
                                                              region_steps=[[contacts[1], contacts[0]]] * 10))
    figure = _by_stem(build_figures(load_sweep(sweep, workers=1)))["fig-8.17"]
    busy, other = figure.panels[0].series
    assert np.allclose(busy.y, 38.5) and np.allclose(other.y, 17.5)        # not 25.5 and 30.5: the seats' means
    assert "more contacts" in busy.label and "seed 0 front, seed 1 back" in figure.caption
    assert np.allclose(figure.panels[1].series[0].y, 17.5)                 # region steps follow the same teammate


def test_stationary_figures_and_extra_grid_values(tmp_path):
    sweep = tmp_path / "st"
    for depth in (0, 4, 24):
        config = job_config(stuck=True, init_depth=depth, total_steps=5000, checkpoint_every=5000)
        write_job(sweep / f"depth{depth}", config, scripted_run([500 + 100 * depth] * 5))
    config = job_config(delta=300, eta=2, total_steps=5000, checkpoint_every=5000)
    write_job(sweep / "demo", config, scripted_run([500] * 10, increments=[(2000, 0.0, 2.0)]))
    figures = _by_stem(build_figures(load_sweep(sweep, workers=1)))
    assert np.allclose(figures["fig-8.02"].panels[0].series[0].y, 2900.0)
    assert np.allclose(figures["fig-8.04"].panels[0].series[0].y, 500.0)
    assert [s.label for s in figures["fig-8.06"].panels[0].series] == ["depth 0", "depth 4"]
    assert [s.style for s in figures["fig-8.06"].panels[0].series] == ["-", "--"]        # no line hides another
    for stem in ("fig-8.02", "fig-8.04", "fig-8.06"):                                   # one fixed range, random play drawn
        panel = figures[stem].panels[0]
        assert panel.ylim == (0.0, 3100.0) and panel.hlines[0][0] == 450.0
    # a delta outside the thesis grid still gets figures of the same form
    extra = figures["fig-extra-delta300-eta2-seeds"]
    assert extra.panels[0].markers[0].x.tolist() == [2000]
    assert extra.title.startswith("In the form of Fig. B.1: ")
    assert isinstance(figures["fig-8.08"], Skipped)


def test_one_table_numbers_names_and_orders_the_thesis_figures():
    numbers = [f.number for f in THESIS_FIGURES]
    assert len(set(numbers)) == len(numbers) == 32
    stems = [f.stem for f in THESIS_FIGURES]
    assert stems[:2] == ["fig-8.02", "fig-8.04"] and stems[-1] == "fig-B.12" and stems == sorted(stems)
    assert THESIS_DELTAS == (500, 800, 1500, 2500) and THESIS_ETAS == (1, 4, 12)
    # looked up by what they show (config values may be floats), not computed from their place
    assert thesis_figure(INCREMENTAL, "eta-means", delta=1500.0).number == "8.13"
    assert thesis_figure(INCREMENTAL, "seeds", delta=800, eta=4.0).number == "B.5"
    assert thesis_figure(TEAM_3D, "team-behaviour", reward="shaped").number == "8.25"
    assert thesis_figure(INCREMENTAL, "eta-panels", delta=300) is None
    assert all(f.drawn_by is EXPERIMENT_FIGURES[f.experiment] for f in THESIS_FIGURES)
    ordered = sorted(["fig-extra-delta300-etas", "fig-B.01", "fig-8.10_ppo.preset-fast", "fig-8.10", "fig-8.09"], key=figure_order)
    assert ordered == ["fig-8.09", "fig-8.10", "fig-8.10_ppo.preset-fast", "fig-B.01", "fig-extra-delta300-etas"]


def test_a_finished_seed_whose_last_episode_ended_early_stays_in_the_mean_to_the_end(tmp_path):
    """Seed 1 plays episodes of 700 steps: its last ends at 29,400 of a 30,000-step job. The mean
    over seeds at the last step holds its last value, rather than dropping it (the longest
    players' episodes end earliest before the budget: leaving them out bends the mean down)."""
    budget = 30_000
    for seed, length in ((0, 600), (1, 700)):
        evals = [(s, 0.0, float(length)) for s in range(3000, budget + 1, 3000)]
        config = job_config(delta=500, eta=1, seed=seed, total_steps=budget, checkpoint_every=10_000)
        write_job(tmp_path / "inc" / f"delta500-eta1-seed{seed}", config,
                  scripted_run([length] * (budget // length), evals=evals))
    sweep = load_sweep(tmp_path / "inc", workers=1)
    assert sweep.jobs["finished"].all()
    series = _by_stem(build_figures(sweep, FigureOptions(window=5)))["fig-8.08"].panels[0].series[0]
    assert series.x[-1] == budget and series.y[-1] == pytest.approx(650.0)


def test_depth_0_draws_each_seed_and_a_mean_only_where_every_seed_has_a_value(tmp_path):
    """Seed 1 stops at 2,000 steps (a job ended at stop_at_eval_length): the mean ends there,
    and each seed's own curve is drawn under it."""
    for seed, episodes in ((0, 10), (1, 4)):
        config = job_config(seed=seed, stuck=True, total_steps=5000, checkpoint_every=5000)
        write_job(tmp_path / "st" / f"depth0-seed{seed}", config, scripted_run([500] * episodes))
    panel = _by_stem(build_figures(load_sweep(tmp_path / "st", workers=1)))["fig-8.04"].panels[0]
    *seeds, mean = panel.series
    assert [s.label for s in seeds] == ["each seed", ""] and seeds[0].x[-1] == 5000 and seeds[1].x[-1] == 2000
    assert mean.label.endswith("(mean of 2 seeds)") and mean.x.max() <= 2000


def test_a_figure_drawn_twice_is_the_same_file_in_every_format(tmp_path):
    """No creation date in a PDF or SVG: regenerating a committed report from the same data
    changes none of its figures."""
    import time

    from slimebot.results.figure_data import Panel, Series
    from slimebot.results.plotting import save

    x = np.arange(0, 500_000, 100_000)
    figure = FigureData("fig-test", "", "a test", "", [Panel("a panel", "length", series=[Series("mean", x, x / 1e3)])], ["job"])
    first = save(figure, tmp_path / "first", ("png", "pdf", "svg"))
    time.sleep(1.1)   # a dated format would now carry another second
    second = save(figure, tmp_path / "second", ("png", "pdf", "svg"))
    assert [p.name for p in first] == ["fig-test.png", "fig-test.pdf", "fig-test.svg"]
    assert [a.read_bytes() == b.read_bytes() for a, b in zip(first, second)] == [True, True, True]
