"""Asynchronous online learning in flight (``online.asynchronous``): reproducible flights, the one-step lag
against a hand-written serial emulation, the serial loop's first step, errors from the background step."""

import copy

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module

from evdepth.apps.fly import FlightStudy
from evdepth.errors import EvdepthInputError
from evdepth.events.batch import collate_events
from evdepth.events.bin_time import is_empty_bin
from evdepth.events.frames import count_frame
from evdepth.fly.arena import build_arena
from evdepth.fly.simulator import fly
from evdepth.train.recurrent import NonFiniteError, RecurrentSchedule
from evdepth.train.step import learning_loss

#: A 0.7 s flight (35 bins: 3 learning steps of T = 10, the last 5 bins a partly filled window, dropped).
TINY = [
    "experiment=fly_smoke",
    "modes=[pt_ol]",
    "flights=1",
    "duration=0.7",
    "dataset.height=40",
    "dataset.width=48",
    "dataset.sim.texture_size=128",
    "dataset.sim.max_time_step=0.02",
    "perception.depth_scale=1.0",
    "heldout.enabled=false",
    "logger.enabled=false",
    "online.lr=1e-3",  # large enough that a step changes the next window's depths and commands
]
STEPS = 3


def study(tmp_path, asynchronous: bool, *overrides) -> FlightStudy:
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose(
            "fly", overrides=[*TINY, f"online.asynchronous={str(asynchronous).lower()}", *overrides]
        )
    return FlightStudy(cfg, tmp_path)


def weights(net: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


def flight(tmp_path, asynchronous: bool, keep_data: bool = False):
    """One pt_ol flight: its record, the learner, its weights and loss after each step (after_learning)."""
    s = study(tmp_path, asynchronous)
    arena = build_arena(s.setup.sim, s.arena_cfg, height=s.height, width=s.width, seed=0)
    network = s.network("pt_ol", 0, arena.K)
    init = weights(network.net)
    after = []
    record = fly(
        arena,
        s.setup,
        network,
        mode="pt_ol",
        seed=0,
        keep_data=keep_data,
        after_learning=lambda: after.append((weights(network.net), network.stats.loss, network.stats.steps)),
    )
    return record, network, init, after, arena, s


def test_asynchronous_flights_are_reproducible(tmp_path):
    first, net_a, _, after_a, _, _ = flight(tmp_path, True)
    second, net_b, _, after_b, _, _ = flight(tmp_path, True)
    assert first.learning_steps == STEPS and [steps for *_, steps in after_a] == [1, 2, 3]
    for name in ("xy", "heading", "command", "piloted"):
        assert np.array_equal(getattr(first, name), getattr(second, name)), name
    assert [loss for _, loss, _ in after_a] == [loss for _, loss, _ in after_b]
    for (w_a, _, _), (w_b, _, _) in zip(after_a, after_b, strict=True):
        assert all(torch.equal(w_a[k], w_b[k]) for k in w_a)

    # Against the serial loop: the first step is the same (window 0 flies with the init in both), the
    # second window flies with the init asynchronously but with step 0's weights serially.
    serial, _, _, after_s, _, _ = flight(tmp_path, False)
    assert serial.learning_steps == STEPS
    assert all(torch.equal(after_s[0][0][k], after_a[0][0][k]) for k in after_a[0][0])
    assert after_s[0][1] == after_a[0][1]
    assert not np.array_equal(serial.command, first.command)


def test_asynchronous_steps_match_a_serial_emulation_of_the_one_step_lag(tmp_path):
    """The asynchronous learner's weights after each step equal those of a plain loop over the recorded
    flight's windows in which window w flies with the weights after step w - 2 and step w applies window
    w's gradient (at those weights) to the weights after step w - 1 with Adam."""
    record, network, init, after, arena, s = flight(tmp_path, True, keep_data=True)
    learning, h, w = s.learning, s.height, s.width
    frames = []
    for j, events in enumerate(record.events):
        frame = np.zeros((2, h, w), dtype=np.float32)
        if not is_empty_bin(events.t, s.setup.min_events):
            frame = count_frame(events.x, events.y, events.p, h, w, source=f"bin {j}")
        frames.append(torch.from_numpy(frame)[None])
    K = torch.as_tensor(arena.K, dtype=torch.float32)[None]

    master = copy.deepcopy(network.net)
    master.load_state_dict(init)
    optimizer = torch.optim.Adam(master.parameters(), lr=learning.lr, fused=learning.fused_adam)
    flown_weights, hidden = weights(master), None
    T = learning.window
    for step in range(STEPS):
        flyer = copy.deepcopy(master)
        flyer.load_state_dict(flown_weights)
        if hidden is None:
            flyer.reset()
        else:
            flyer.restore(hidden)
        outputs = [flyer(frames[k]) for k in range(step * T, (step + 1) * T)]
        hidden = flyer.hidden.detach()
        depths = torch.stack([d for d, _ in outputs], dim=1)
        poses = torch.stack([p for _, p in outputs], dim=1)
        batch = collate_events([record.events[step * T : (step + 1) * T]], s.setup.min_events)
        terms = learning_loss(depths, poses, K, batch, network.schedule.backend, learning)
        flown_weights = weights(master)  # the next window flies with the weights after step `step` - 1
        terms.total.backward()
        optimizer.zero_grad(set_to_none=True)
        for target, source in zip(master.parameters(), flyer.parameters(), strict=True):
            target.grad = source.grad
        torch.nn.utils.clip_grad_norm_(master.parameters(), learning.grad_clip)
        optimizer.step()
        assert float(terms.total.detach()) == after[step][1]
        expected = weights(master)
        assert all(torch.equal(expected[k], after[step][0][k]) for k in expected), f"step {step}"


def test_an_error_in_the_background_step_is_raised_in_the_main_thread(tmp_path, monkeypatch):
    """Non-finite gradients (a finite loss whose backward is NaN) stop the asynchronous flight with the
    serial loop's error (the same one line, naming the window's bin), raised by the flight when it waits
    for the background step; nothing hangs."""
    window_loss = RecurrentSchedule.window_loss

    def nan_gradients(self, depths, *args, **kwargs):
        terms = window_loss(self, depths, *args, **kwargs)
        terms.total = terms.total + (depths.sum() * 0.0).sqrt()  # + 0, whose gradient is 0 * inf = NaN
        return terms

    monkeypatch.setattr(RecurrentSchedule, "window_loss", nan_gradients)
    messages = {}
    for asynchronous in (False, True):
        with pytest.raises(NonFiniteError) as error:
            flight(tmp_path, asynchronous)
        messages[asynchronous] = str(error.value)
    assert messages[True] == messages[False]
    assert messages[True].startswith("non-finite gradients in flight pt_ol/0 at bin 9: grad of ")
    assert "\n" not in messages[True]


def test_a_non_boolean_asynchronous_is_refused(tmp_path):
    with pytest.raises(EvdepthInputError, match=r"online.asynchronous.*true or false"):
        study(tmp_path, True, "online.asynchronous=sometimes")
