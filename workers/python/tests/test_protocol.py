"""The protocol loop (satsplat_worker.protocol.serve) with a stand-in backend: no model needed."""

import io
import json

from satsplat_worker import protocol


class EchoBackend:
    name = "echo"
    capabilities = ("depth",)

    def __init__(self):
        self.seen = []

    def answer(self, request):
        self.seen.append(request["id"])
        if request["input"] == "boom.tif":
            raise RuntimeError("CUDA out of memory")
        return "disparity"


def run(lines):
    out, log = io.StringIO(), io.StringIO()
    status = protocol.serve(EchoBackend(), iter(lines), out, log)
    return status, [json.loads(line) for line in out.getvalue().splitlines()]


def test_handshake_then_replies_in_order_until_shutdown():
    status, msgs = run([
        '{"id": 1, "op": "depth", "input": "a.tif", "output": "d.tif", "width": 4, "height": 3}\n',
        "\n",
        "not json\n",
        '{"id": 3, "op": "teleport", "input": "a", "output": "b"}\n',
        '{"id": 4, "op": "refine", "input": "a.tif", "output": "r.tif", "seed": 1, "width": 4, "height": 3}\n',
        '{"id": 5, "op": "depth", "input": "boom.tif", "output": "d.tif", "width": 4, "height": 3}\n',
        '{"id": 6, "op": "depth", "input": "a.tif", "output": "d.tif", "width": -1, "height": 3}\n',
        '{"id": 7, "op": "shutdown"}\n',
        '{"id": 8, "op": "depth", "input": "a.tif", "output": "d.tif", "width": 4, "height": 3}\n',
    ])
    assert status == 0
    assert msgs[0] == {"protocol": "satsplat-worker", "version": 1, "backend": "echo", "capabilities": ["depth"]}
    replies = msgs[1:]
    assert [r["id"] for r in replies] == [1, None, 3, 4, 5, 6, 7]  # nothing after shutdown
    assert replies[0]["ok"] and replies[0]["depth_kind"] == "disparity" and replies[0]["output"] == "d.tif"
    assert not replies[1]["ok"] and "not JSON" in replies[1]["error"]
    assert not replies[2]["ok"] and "unknown op 'teleport'" in replies[2]["error"]
    assert not replies[3]["ok"] and "cannot 'refine'" in replies[3]["error"]
    assert not replies[4]["ok"] and "RuntimeError: CUDA out of memory" in replies[4]["error"]
    assert "\n" not in replies[4]["error"]
    assert not replies[5]["ok"] and "negative size" in replies[5]["error"]
    assert replies[6] == {"id": 7, "ok": True, "seconds": 0.0}


def test_end_of_input_ends_the_loop():
    status, msgs = run([])
    assert status == 0 and len(msgs) == 1
