"""Fixtures: the tiny random-weight models (tiny_models.py), built once per test run in a temporary folder and
loaded back through the worker's real loading path (python -m satsplat_worker --model DIR), and the worker as a
child process on pipes."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import tifffile

from tiny_models import build_all

WORKER_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# A worker's start and one request on a tiny model take seconds; this bounds a hung worker.
WORKER_TIMEOUT_S = 120


@pytest.fixture(scope="session")
def models(tmp_path_factory):
    return build_all(str(tmp_path_factory.mktemp("models")))


def write_render(path, width, height, hole=True, seed=0):
    """A protocol input: 4 bands (RGB, alpha) Float32, a shadow-like dark band, and a hole (alpha 0, NaN)."""
    rng = np.random.default_rng(seed)
    img = np.empty((height, width, 4), np.float32)
    img[:, :, :3] = 0.6 + 0.1 * rng.random((height, width, 3))
    img[:, : width // 3, :3] *= 0.3  # the shadow
    img[:, :, 3] = 1.0
    if hole:
        img[: height // 4, -width // 4:, :3] = np.nan
        img[: height // 4, -width // 4:, 3] = 0.0
    tifffile.imwrite(path, img, photometric="rgb", planarconfig="contig", extrasamples=["unassalpha"])
    return path


class Worker:
    """python -m satsplat_worker as satsplat runs it: JSON lines on pipes, stderr kept for the messages."""

    def __init__(self, args, log_path):
        env = dict(os.environ)
        env["PYTHONPATH"] = WORKER_ROOT + os.pathsep + env.get("PYTHONPATH", "")
        self.log = open(log_path, "w+")
        self.proc = subprocess.Popen([sys.executable, "-m", "satsplat_worker", *args], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self.log, text=True, env=env)
        self.next_id = 0

    def line(self):
        line = self.proc.stdout.readline()
        assert line, "the worker closed its stdout; its log:\n" + self.log_text()
        return json.loads(line)

    def request(self, **fields):
        self.next_id += 1
        fields["id"] = self.next_id
        self.proc.stdin.write(json.dumps(fields) + "\n")
        self.proc.stdin.flush()
        reply = self.line()
        assert reply["id"] == self.next_id
        return reply

    def log_text(self):
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def close(self):
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=WORKER_TIMEOUT_S)
        self.log.close()
        return self.proc.returncode


@pytest.fixture
def start_worker(tmp_path):
    workers = []

    def start(*args):
        w = Worker(list(args), str(tmp_path / f"worker{len(workers)}.log"))
        workers.append(w)
        return w

    yield start
    for w in workers:
        if w.proc.poll() is None:
            w.proc.kill()
            w.proc.wait()
        if not w.log.closed:
            w.log.close()
