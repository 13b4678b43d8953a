"""The HFO run's supervision and ``dcdac hfo build`` / ``eval`` without the real server: a stand-in
``bin/HFO`` (a short Python script) that prints what HFO's trainer prints, finishes, hangs or dies."""

from __future__ import annotations

import json
import math
import re
import socket
import sys
import textwrap
import time
from pathlib import Path

import pytest

from dcdac_jax.cli import main
from dcdac_jax.cli.hfo import eval_output_path
from dcdac_jax.hfo.build import find_build, install_command, missing_packages, point_at_local_sources
from dcdac_jax.hfo.match import Trial, free_port, read_trials, supervise
from dcdac_jax.progress import Progress

ROOT = Path(__file__).parents[2]
RECORDED = (ROOT / "tests" / "fixtures" / "hfo_1v1_5_trials.txt").read_text()


def test_trials_are_read_from_the_servers_end_of_trial_lines():
    trials = read_trials(RECORDED)
    # EndOfTrial frames 98, 169, 251, 305, 413: each trial's length is the gap to the previous one
    assert trials == [Trial("GOAL", 98), Trial("CAPTURED_BY_DEFENSE", 71), Trial("GOAL", 82), Trial("GOAL", 54),
                      Trial("GOAL", 108)]  # fmt: skip
    with pytest.raises(ValueError, match="KICKED_OFF"):
        read_trials("EndOfTrial: 0 / 1 50 KICKED_OFF\n")


def test_a_busy_port_is_skipped():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        busy = s.getsockname()[1]
        port = free_port(busy - 1, span=3)  # busy - 1 .. busy + 1 includes the bound port
        assert port not in (busy - 2, busy - 1, busy)
        assert busy not in range(port, port + 3)


def _fake_server(tmp_path: Path, body: str) -> list[str]:
    script = tmp_path / "fake_hfo.py"
    script.write_text("import sys, time\n" + textwrap.dedent(body))
    return [sys.executable, str(script)]


FINISHES = """
    print("Waiting for player-controlled agent base_left-0")
    time.sleep(0.5)
    print("Starting game")
    for i, (frame, what) in enumerate([(90, "GOAL-7"), (170, "OUT_OF_BOUNDS"), (400, "OUT_OF_TIME")]):
        time.sleep(0.1)
        print(f"EndOfTrial: {int(i == 0)} / {i + 1} {frame} {what}")
"""


def test_a_finished_run_keeps_every_trial_and_the_agent_exits(tmp_path):
    seen = []
    agent = [sys.executable, "-c", "import time; time.sleep(0.2)"]
    m = supervise(_fake_server(tmp_path, FINISHES), {}, tmp_path, [agent], tmp_path / "w", seen.extend, poll_s=0.05)
    assert m.stopped is None and m.agent_codes == [0]
    assert [t.outcome for t in m.trials] == ["GOAL", "OUT_OF_BOUNDS", "OUT_OF_TIME"]
    assert [t.cycles for t in m.trials] == [90, 80, 230]
    assert seen == m.trials  # the callback saw each trial once


def test_a_hung_run_is_stopped_after_the_stall_time_with_its_finished_trials(tmp_path):
    hangs = FINISHES.replace('(400, "OUT_OF_TIME")]', '(400, "OUT_OF_TIME")][:2]') + "    time.sleep(600)\n"
    t0 = time.perf_counter()
    m = supervise(_fake_server(tmp_path, hangs), {}, tmp_path, [], tmp_path / "w", stall_s=1.5, poll_s=0.05)
    assert time.perf_counter() - t0 < 15
    assert m.stopped is not None and "no trial ended" in m.stopped
    assert len(m.trials) == 2


def test_a_failing_agent_stops_the_run(tmp_path):
    slow = FINISHES.replace("time.sleep(0.1)", "time.sleep(2)")
    agent = [sys.executable, "-c", "raise SystemExit(3)"]
    m = supervise(_fake_server(tmp_path, slow), {}, tmp_path, [agent], tmp_path / "w", poll_s=0.05)
    assert m.stopped == "agent 0 exited with code 3"
    assert len(m.trials) < 3


def test_a_server_that_dies_is_reported(tmp_path):
    dies = 'print("Waiting for player-controlled agent base_left-0")\nraise SystemExit(2)\n'
    agents = [[sys.executable, "-c", "import time; time.sleep(30)"]] * 2
    m = supervise(_fake_server(tmp_path, dies), {}, tmp_path, agents, tmp_path / "w", poll_s=0.05)
    assert m.stopped is not None and "before every agent connected" in m.stopped and m.trials == []
    crashes = FINISHES.replace("time.sleep(0.1)", "time.sleep(0.1); assert i < 1")
    m = supervise(_fake_server(tmp_path, crashes), {}, tmp_path, [], tmp_path / "w", poll_s=0.05)
    assert m.stopped == "the server exited with code 1" and len(m.trials) == 1


def test_missing_build_packages_are_named_with_their_install_command():
    assert missing_packages(lambda name: True) == []
    lacking = missing_packages(lambda name: "FlexLexer" not in name and name != "flex")
    assert lacking == ["flex", "libfl-dev"]
    assert install_command(lacking) == "apt-get update && apt-get install -y flex libfl-dev"


HFO_CMAKELISTS = """project(hfo)
ExternalProject_Add(rcssserver
  GIT_REPOSITORY "https://github.com/mhauskn/rcssserver.git"
  GIT_TAG "master"
  CMAKE_ARGS -DCMAKE_BUILD_TYPE=MinSizeRel
)
ExternalProject_Add(librcsc
  GIT_REPOSITORY "https://github.com/mhauskn/librcsc.git"
  GIT_TAG "master"
  CMAKE_ARGS -DCMAKE_BUILD_TYPE=${CMAKE_BUILD_TYPE}
)
"""


def test_the_build_points_hfos_downloads_at_local_checkouts():
    out = point_at_local_sources(HFO_CMAKELISTS, {"rcssserver": Path("/b/rcssserver"), "librcsc": Path("/b/librcsc")})
    assert "GIT_REPOSITORY" not in out and "GIT_TAG" not in out
    assert 'ExternalProject_Add(rcssserver\n  SOURCE_DIR "/b/rcssserver"\n  CMAKE_ARGS' in out
    assert 'ExternalProject_Add(librcsc\n  SOURCE_DIR "/b/librcsc"\n' in out
    with pytest.raises(ValueError, match="rcssserver"):
        point_at_local_sources(out, {"rcssserver": Path("/b/rcssserver")})  # already pointed: no such block


def test_a_missing_build_says_how_to_make_one(tmp_path):
    with pytest.raises(FileNotFoundError, match="dcdac hfo build --prefix"):
        find_build(tmp_path)
    tree = tmp_path / "hfo"
    (tree / "bin").mkdir(parents=True)
    (tree / "hfo").mkdir()
    (tree / "bin" / "HFO").write_text("")
    (tree / "hfo" / "hfo.py").write_text("")
    assert find_build(tmp_path) == tree.resolve() == find_build(tree)


def test_progress_off_a_terminal_is_plain_lines(tmp_path):
    path = tmp_path / "log.txt"
    with open(path, "w") as f, Progress(10, "trials", "hfo eval", every_s=0.0, file=f) as p:
        p.update(4, "goal rate 0.500")
        p.update(6)
    lines = path.read_text().splitlines()
    assert "\r" not in path.read_text() and len(lines) == 3  # one line per update, one at the end
    assert lines[0].startswith("hfo eval: 4/10 trials in ") and lines[0].endswith("goal rate 0.500")
    assert lines[-1].startswith("hfo eval: 10/10 trials")
    assert "(rate from the next update on)" in lines[0]  # one update: no rate (not "0 trials/s")
    assert re.search(r"\(\d\S* trials/s, 0 s left\)", lines[-1]), lines[-1]


NPC_HFO = """
    import re
    args = " ".join(sys.argv)
    n = int(re.search(r"--trials=(\\d+)", args).group(1))
    hang = "--seed=99" in args
    print("Starting game", flush=True)
    frame, goals = 0, 0
    for i in range(n):
        if hang and i == 3:
            time.sleep(600)
        frame += 80
        goals += i % 2 == 0
        print(f"EndOfTrial: {goals} / {i + 1} {frame} {'GOAL-9' if i % 2 == 0 else 'CAPTURED_BY_DEFENSE-1'}")
        time.sleep(0.02)
    print(f"TotalFrames = {frame}, AvgFramesPerTrial = 80.0, AvgFramesPerGoal = 80.0")
    print(f"Trials             : {n}")
    print(f"Goals              : {goals}")
    print(f"Defense Captured   : {n - goals}")
    print("Balls Out of Bounds: 0")
    print("Out of Time        : 0")
"""


@pytest.fixture
def fake_build(tmp_path):
    tree = tmp_path / "build" / "hfo"
    (tree / "bin").mkdir(parents=True)
    (tree / "hfo").mkdir()
    (tree / "bin" / "HFO").write_text("import sys, time\n" + textwrap.dedent(NPC_HFO))
    (tree / "hfo" / "hfo.py").write_text("")
    (tree.parent / "versions.json").write_text(json.dumps({"hfo": "b8b2a1d", "rcssserver": "82212ee"}))
    return tree.parent


def test_hfo_eval_of_agent2d_writes_the_result(fake_build, tmp_path, capsys):
    out = tmp_path / "r" / "eval.json"
    main(["hfo", "eval", "--policy", "agent2d", "--scenario", "2v2", "--trials", "7", "--hfo", str(fake_build),
          "--out", str(out)])  # fmt: skip
    doc = json.loads(out.read_text())
    assert doc["trials"] == doc["episodes"] == 7 and doc["stopped"] is None
    assert doc["goal_rate"] == pytest.approx(4 / 7) and doc["ci95"][0] < 4 / 7 < doc["ci95"][1]
    assert doc["outcomes"] == {"GOAL": 4, "CAPTURED_BY_DEFENSE": 3, "OUT_OF_BOUNDS": 0, "OUT_OF_TIME": 0}
    assert math.isclose(sum(doc["outcome_shares"].values()), 1.0)
    assert doc["mean_length"] == 80.0 and doc["hfo"]["hfo"] == "b8b2a1d" and doc["fullstate"] is False
    assert doc["hfo_stats"]["trials"] == 7 and doc["command"].startswith("bin/HFO --headless --no-logging")
    assert "goal rate 0.571" in capsys.readouterr().out


def test_hfo_eval_of_a_hung_run_keeps_the_finished_trials(fake_build, tmp_path):
    out = tmp_path / "eval.json"
    with pytest.raises(SystemExit) as stop:
        main(["hfo", "eval", "--policy", "agent2d", "--trials", "10", "--seed", "99", "--hfo", str(fake_build),
              "--out", str(out), "--stall-s", "2"])  # fmt: skip
    assert stop.value.code == 1
    doc = json.loads(out.read_text())
    assert doc["trials"] == 3 and doc["trials_requested"] == 10 and "no trial ended" in doc["stopped"]


def test_hfo_eval_rejects_bad_requests(tmp_path):
    with pytest.raises(SystemExit, match="--greedy"):
        main(["hfo", "eval", "--policy", "scripted", "--greedy", "--hfo", str(tmp_path)])
    with pytest.raises(SystemExit, match="plays 2v2"):
        main(["hfo", "eval", "--policy", "pretrained:2v2", "--scenario", "4v5", "--hfo", str(tmp_path)])
    with pytest.raises(SystemExit, match="dcdac hfo build"):
        main(["hfo", "eval", "--policy", "agent2d", "--hfo", str(tmp_path), "--out", str(tmp_path / "e.json")])
    with pytest.raises(SystemExit, match="--trials"):
        main(["hfo", "eval", "--policy", "agent2d", "--trials", "0"])


def test_results_default_beside_a_run_or_here(tmp_path):
    assert eval_output_path(str(tmp_path), "2v2", True, 3) == tmp_path / "hfo-eval-fullstate-seed3.json"
    assert eval_output_path("pretrained:2v2", "2v2", False, 1) == Path("hfo-eval-2v2-2v2-noisy-seed1.json")
