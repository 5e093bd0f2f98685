"""``stereonav bench --pipeline``: a short smoke run and its JSON fields."""

from __future__ import annotations

import json
import mmap
import os
import subprocess
import sys
import threading
import time

import pytest

from stereonav.common.datasets import scenes
from stereonav.tools.bench import bench_pipeline


def test_memory_of_this_process():
    mem = bench_pipeline.memory_kb(os.getpid())
    assert mem["vmhwm_kb"] >= mem["vmrss_kb"] > 1000


@pytest.mark.parametrize("argv, words", [
    (["--sizes", "big"], "WIDTHxHEIGHT"),
    (["--seconds", "0"], "--seconds must be > 0"),
    (["--sizes", "80x60"], "too small"),
    (["--load", "-1"], "--load must be 0..64"),
])
def test_bad_flags_are_exit_2(argv, words, capsys):
    assert bench_pipeline.main(argv) == 2
    assert words in capsys.readouterr().err


def test_cpu_ms_counts_this_process_work():
    before = bench_pipeline.cpu_ms(os.getpid())
    end = time.process_time() + 0.2
    while time.process_time() < end:
        pass
    assert bench_pipeline.cpu_ms(os.getpid()) - before >= 150
    assert bench_pipeline.cpu_ms(2**22 + 12345) != bench_pipeline.cpu_ms(2**22 + 12345)  # nan


def test_process_counters_count_faults_switches_and_threads():
    before = bench_pipeline.proc_counters(os.getpid())
    # 2048 fresh pages, touched: an anonymous mapping (a bytearray may come from heap
    # pages an earlier test touched, once bound_heap has raised the mmap threshold)
    fresh = mmap.mmap(-1, 8 << 20)
    for i in range(0, len(fresh), 4096):
        fresh[i] = 1
    time.sleep(0.01)  # at least one voluntary switch
    after = bench_pipeline.proc_counters(os.getpid())
    assert after["minflt"] - before["minflt"] >= 1500
    assert after["ctxsw"] > before["ctxsw"]
    assert after["threads"] >= 1 and after["cpu_ms"] >= before["cpu_ms"]
    gone = bench_pipeline.proc_counters(2**22 + 12345)
    assert all(v != v for v in gone.values())  # nan for a process that does not exist


def test_process_counters_count_the_wait_for_a_core():
    # one busy process per core beside this thread's own busy loop: more runnable threads
    # than cores, so this process waits in the run queue
    before = bench_pipeline.proc_counters(os.getpid())
    with bench_pipeline.BusyLoad(os.cpu_count() or 1, 5.0):
        end = time.perf_counter() + 0.3
        while time.perf_counter() < end:
            pass
    after = bench_pipeline.proc_counters(os.getpid(), since=before)
    assert after["runq_wait_ms"] > 1.0 and after["cpu_ms"] >= 0


def test_counters_since_a_reading_go_thread_by_thread():
    # a thread with 100 switches of its own ends between the readings: summed over the
    # live threads, the process would seem to have switched fewer times than before
    done = threading.Event()

    def switching() -> None:
        for _ in range(100):
            time.sleep(0.0005)
        done.wait()

    thread = threading.Thread(target=switching)
    thread.start()
    time.sleep(0.3)
    before = bench_pipeline.proc_counters(os.getpid())
    done.set()
    thread.join()
    time.sleep(0.01)  # this thread: a switch or two
    after = bench_pipeline.proc_counters(os.getpid(), since=before)
    assert 1 <= after["ctxsw"] < 50
    assert after["runq_wait_ms"] >= 0 and after["cpu_ms"] >= 0
    totals = bench_pipeline.proc_counters(os.getpid())
    assert totals["ctxsw"] < before["ctxsw"]  # what the live threads' sum alone would say


def test_busy_load_keeps_cores_busy_and_ends_by_itself():
    with bench_pipeline.BusyLoad(1, 3.0) as load:
        (proc,) = load.procs
        start = bench_pipeline.cpu_ms(proc.pid)
        # spinning, not sleeping: CPU time grows while it lives (however loaded the host)
        while proc.poll() is None and bench_pipeline.cpu_ms(proc.pid) - start < 50:
            time.sleep(0.05)
        assert proc.poll() is None, "ended before it had used 50 ms of CPU"
        assert proc.wait(timeout=30) == 0                      # ends at its deadline
    with bench_pipeline.BusyLoad(2, 60.0) as load:
        pass                                                   # leaving the block ends them
    assert all(p.poll() is not None for p in load.procs)


def test_stage_breakdown_times_every_stage():
    frames = scenes.sample_pairs((160, 120))
    stages = bench_pipeline.stage_breakdown((160, 120), frames, 32, rounds=2)
    assert {key for _, key in bench_pipeline.STAGES} == set(stages)
    for timing in stages.values():
        assert timing["wall_ms"] >= 0 and timing["cpu_ms"] >= 0
    assert stages["match"]["wall_ms"] > stages["pair_decode"]["wall_ms"]


@pytest.mark.slow
def test_smoke_run_prints_json_with_every_field():
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "bench", "--pipeline",
                          "--seconds", "0.5", "--sizes", "160x120", "--json"],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    result = json.loads(out.stdout)
    (run,) = result["runs"]
    assert run["size"] == "160x120" and run["sustainable_hz"] > 0
    for phase in ("nominal", "overload"):
        m = run[phase]
        assert m["sent"] > 0 and 0 < m["decided"] <= m["sent"]
        assert set(m["dropped"]) == {"disparity", "decide"}
        for name in ("latency_ms", "compute_ms", "overhead_ms", "wait_ms"):
            assert {"p50", "p99", "max"} <= set(m[name])
        assert m["latency_ms"]["p50"] > m["compute_ms"]["p50"] > 0
    assert run["nominal"]["rate_hz"] == 30.0
    assert isinstance(run["overload"]["p99_under_3x_compute"], bool)
    for name in ("router", "disparity", "decide"):
        assert result["memory"][name]["vmrss_kb"] > 10_000
    nominal = run["nominal"]
    assert set(nominal["hop_ms"]) == {"pair", "disparity", "direction"}
    assert nominal["hop_ms"]["pair"]["p50"] > 0
    assert nominal["cpu_ms_per_frame"]["disparity"] > 0
    assert set(nominal["cpu_ms_per_frame"]) == {"camera", "router", "disparity", "decide"}
    for what in ("cpu_ms", "minflt", "ctxsw", "runq_wait_ms"):
        assert set(nominal[f"{what}_per_handled"]) == set(nominal["cpu_ms_per_frame"])
    assert nominal["ctxsw_per_handled"]["disparity"] > 0
    assert nominal["threads"]["disparity"] >= 2
    assert run["stages"]["match"]["cpu_ms"] > 0
    assert result["load"] == 0
    probe = result["zenoh_one_way"]  # Zenoh alone between two processes, same run
    assert probe["sent"] == bench_pipeline.PROBE_COUNT and probe["returned"] >= 90
    assert 0 < probe["one_way_ms"]["p50"] < nominal["latency_ms"]["p50"]
    # each hop against Zenoh alone for that hop's message, measured in the same run
    hops = run["zenoh_one_way"]
    assert set(hops) == {"pair", "disparity", "direction"}
    assert hops["pair"]["payload_bytes"] > 2 * 160 * 120 > hops["disparity"]["payload_bytes"]
    assert hops["disparity"]["payload_bytes"] > 160 * 120 > 1000 > hops["direction"][
        "payload_bytes"]
    for hop, probe in hops.items():
        assert probe["sent"] == bench_pipeline.HOP_PROBE_COUNT and probe["returned"] >= 50
        assert nominal["zenoh_one_way_ms"][hop] == probe["one_way_ms"]["p50"] > 0
        assert nominal["hop_over_one_way"][hop] == pytest.approx(
            nominal["hop_ms"][hop]["p50"] / probe["one_way_ms"]["p50"], abs=0.01)
    # and again while the frames ran, on the same cores
    during = run["zenoh_one_way_during"]
    assert set(during) == set(hops) and all(p["returned"] >= 5 for p in during.values())
    assert nominal["during_frames"]["zenoh_one_way_ms"] == {
        hop: p["one_way_ms"]["p50"] for hop, p in during.items()}
    three = sum(nominal["zenoh_one_way_ms"].values())
    assert nominal["zenoh_three_hops_ms"] == pytest.approx(three, abs=0.001)
    assert nominal["overhead_over_one_way"] == pytest.approx(
        nominal["overhead_ms"]["p50"] / three, rel=0.02)
    # the three hops in sequence: at least the sum of the fastest, at most of the slowest
    chain = nominal["zenoh_chain_p50_ms"]
    assert sum(min(p["samples_ms"]) for p in hops.values()) <= chain <= sum(
        max(p["samples_ms"]) for p in hops.values())
    # the overhead's parts add up to it (means), each frame's wait included once
    parts = nominal["overhead_parts_mean_ms"]
    assert set(parts) == {"pair", "wait", "disparity", "decide", "direction"}
    assert sum(parts.values()) == pytest.approx(nominal["overhead_mean_ms"], abs=0.01)
    assert nominal["overhead_beyond_wait_ms"]["p50"] <= nominal["overhead_ms"]["p99"]
    assert nominal["decide_wait_ms"] >= 0
    assert 0 < nominal["camera_publish_ms"]["p50"] < nominal["hop_ms"]["pair"]["p99"]
    assert all(v >= 0 for v in nominal["runq_wait_ms_per_handled"].values())


def test_hop_payloads_are_the_messages_of_the_run_size():
    frames = scenes.sample_pairs((320, 240))
    sizes = bench_pipeline.hop_payload_bytes(frames, 64)
    assert 2 * 320 * 240 < sizes["pair"] < 2 * 320 * 240 + 400
    assert 320 * 240 < sizes["disparity"] < 320 * 240 + 400
    assert 100 < sizes["direction"] < 400


def test_the_bus_is_judged_against_zenoh_hop_by_hop():
    nominal = {"hop_ms": {"pair": {"p50": 0.9}, "disparity": {"p50": 0.6},
                          "direction": {"p50": 0.5}},
               "overhead_ms": {"p50": 3.0}}
    probes = {hop: {"one_way_ms": {"p50": v}} for hop, v in
              (("pair", 0.45), ("disparity", 0.3), ("direction", 0.25))}
    got = bench_pipeline.bus_against_zenoh(nominal, probes)
    assert got["hop_over_one_way"] == {"pair": 2.0, "disparity": 2.0, "direction": 2.0}
    assert got["zenoh_three_hops_ms"] == 1.0 and got["overhead_over_one_way"] == 3.0
    probes["pair"]["one_way_ms"]["p50"] = None   # no pong came back
    assert bench_pipeline.bus_against_zenoh(nominal, probes)["overhead_over_one_way"] is None


def test_three_hops_in_sequence_are_the_median_of_their_sum():
    # one slow wake-up in four on each hop: each hop's median is 1 ms, but a frame
    # crossing three such hops meets a slow one more often than not
    hop = [1.0, 1.0, 1.0, 5.0]
    assert bench_pipeline.chain_p50_ms([hop, hop, hop]) == 7.0  # not 3 x 1.0
    assert bench_pipeline.chain_p50_ms([[1.0], [2.0], [3.0]]) == 6.0
    assert bench_pipeline.chain_p50_ms([[1.0], [], [3.0]]) is None
    nominal = {"hop_ms": {h: {"p50": 1.0} for h in ("pair", "disparity", "direction")},
               "overhead_ms": {"p50": 14.0}, "overhead_beyond_wait_ms": {"p50": 10.5}}
    probes = {h: {"one_way_ms": {"p50": 1.0}, "samples_ms": hop, "mean_ms": 2.0}
              for h in ("pair", "disparity", "direction")}
    got = bench_pipeline.bus_against_zenoh(nominal, probes)
    assert got["zenoh_three_hops_ms"] == 3.0 and got["overhead_over_one_way"] == 4.67
    assert got["zenoh_chain_p50_ms"] == 7.0 and got["overhead_over_chain"] == 2.0
    assert got["overhead_beyond_wait_over_chain"] == 1.5
    assert got["zenoh_one_way_mean_ms"] == {"pair": 2.0, "disparity": 2.0, "direction": 2.0}


@pytest.mark.slow
def test_load_and_peer_mode_run():
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "bench", "--pipeline",
                          "--seconds", "0.5", "--sizes", "160x120", "--load", "1",
                          "--mode", "peer"], capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "1 busy processes beside the pipeline" in out.stdout
    assert "hop pair: publish -> disparity" in out.stdout
