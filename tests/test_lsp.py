"""The language server (pzc/lsp.py), driven through its protocol: `python -m pzc.lsp` as a
subprocess speaking JSON-RPC over stdio with Content-Length framing, as an editor does.

``python tests/test_lsp.py`` measures the diagnostics latency after an edit on every
example (docs/performance.md, "Language server")."""
from __future__ import annotations

import json
import queue
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
pytest.importorskip("pygls", reason="the language server needs the [lsp] extra (pip install 'pzc[lsp]')")

from pzc import lsp  # noqa: E402

WAIT_S = 120  # a safety net against a hung server, never an expected duration


class LspClient:
    """A minimal LSP client: requests wait for their response; notifications queue up."""

    def __init__(self, command: tuple = ("-m", "pzc.lsp")):
        self.proc = subprocess.Popen([sys.executable, *command], cwd=ROOT, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        self.messages: queue.Queue = queue.Queue()
        self.next_id = 0
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        out = self.proc.stdout
        while True:
            headers = {}
            while (line := out.readline()) not in (b"\r\n", b""):
                key, _, value = line.decode("ascii").partition(":")
                headers[key.strip().lower()] = value.strip()
            if not headers:
                return
            self.messages.put(json.loads(out.read(int(headers["content-length"]))))

    def send(self, message: dict) -> None:
        body = json.dumps({"jsonrpc": "2.0", **message}).encode("utf-8")
        self.proc.stdin.write(b"Content-Length: %d\r\n\r\n" % len(body) + body)
        self.proc.stdin.flush()

    def request(self, method: str, params: dict):
        self.next_id += 1
        self.send({"id": self.next_id, "method": method, "params": params})
        while True:
            message = self.messages.get(timeout=WAIT_S)
            if message.get("id") == self.next_id and "method" not in message:
                assert "error" not in message, message
                return message["result"]

    def notify(self, method: str, params: dict) -> None:
        self.send({"method": method, "params": params})

    def diagnostics(self, uri: str) -> list[dict]:
        """The next diagnostics published for ``uri``."""
        while True:
            message = self.messages.get(timeout=WAIT_S)
            if message.get("method") == "textDocument/publishDiagnostics" and message["params"]["uri"] == uri:
                return message["params"]["diagnostics"]

    def open(self, path: Path, text: str | None = None) -> tuple[str, list[dict]]:
        uri = path.resolve().as_uri()
        self.notify("textDocument/didOpen", {"textDocument": {
            "uri": uri, "languageId": "pzs", "version": 1, "text": path.read_text() if text is None else text}})
        return uri, self.diagnostics(uri)

    def change(self, uri: str, version: int, text: str) -> None:
        self.notify("textDocument/didChange", {"textDocument": {"uri": uri, "version": version},
                                               "contentChanges": [{"text": text}]})

    def close(self) -> None:
        self.request("shutdown", None)
        self.notify("exit", None)
        self.proc.wait(timeout=WAIT_S)


@pytest.fixture(scope="module")
def client():
    c = LspClient()
    result = c.request("initialize", {"processId": None, "rootUri": ROOT.as_uri(), "capabilities": {}})
    c.notify("initialized", {})
    c.capabilities = result["capabilities"]
    yield c
    c.close()


def at(line: int, character: int) -> dict:
    return {"line": line, "character": character}


def test_pzc_lsp_is_the_same_server():
    """`pzc lsp --stdio` (the CLI's command) serves the same protocol and diagnostics."""
    c = LspClient(("-m", "pzc", "lsp", "--stdio"))
    try:
        assert "hoverProvider" in c.request("initialize", {"processId": None, "rootUri": ROOT.as_uri(),
                                                           "capabilities": {}})["capabilities"]
        c.notify("initialized", {})
        _, diagnostics = c.open(EXAMPLES / "brief.pzs", "actuator a { inertia 1 kg }\n")
        assert diagnostics and all("range" in d for d in diagnostics)
    finally:
        c.close()


def test_initialize_announces_the_features(client):
    caps = client.capabilities
    assert caps["hoverProvider"] and caps["definitionProvider"] and "completionProvider" in caps
    assert caps["textDocumentSync"]["change"] == 1  # full text on every change


def test_diagnostics_carry_the_ranges_of_pzc_check(client, tmp_path):
    bad = tmp_path / "bad.pzs"
    text = (EXAMPLES / "brief.pzs").read_text().replace("supply 20 V", "supply 20 Vx")
    uri, found = client.open(bad, text)
    assert len(found) == 1
    [diag] = found
    line = text.split("\n").index("    supply 20 Vx")
    assert diag["range"] == {"start": at(line, 14), "end": at(line, 16)}  # the text 'Vx'
    assert (diag["code"], diag["severity"], diag["source"]) == ("E-unit", 1, "pzc")
    assert diag["message"].startswith("unknown unit 'Vx'") and "help: did you mean 'V'?" in diag["message"]
    client.change(uri, 2, text.replace("20 Vx", "20 V"))
    assert client.diagnostics(uri) == []  # the fix clears them
    client.change(uri, 3, text.replace("supply 20 Vx", "supply 20 V {"))
    [syntax] = client.diagnostics(uri)
    assert syntax["code"] == "E-syntax" and syntax["range"]["start"]["line"] == line


def test_every_example_opens_with_the_diagnostics_of_pzc_check(client):
    for path in sorted(EXAMPLES.glob("*.pzs")):
        _, found = client.open(path)
        expected = lsp.diagnostics_of(path.read_text(), str(path.resolve()))
        assert [d["message"].split("\n")[0] for d in found] == [d.message for d in expected], path.name
        assert [d["range"]["start"] for d in found] == [at(d.span.line - 1, d.span.column - 1) for d in expected]


def test_hover_gives_a_quantity_in_si_units_with_its_dimension(client):
    path = EXAMPLES / "brief.pzs"
    uri, _ = client.open(path)
    lines = path.read_text().split("\n")
    line = lines.index("    leakage     3 GOhm")
    hover = client.request("textDocument/hover", {"textDocument": {"uri": uri}, "position": at(line, 19)})
    value = hover["contents"]["value"]
    assert value.startswith("**3 GOhm** = 3e+09 Ohm")
    assert "dimension: [mass] * [length] ** 2 / [time] ** 3 / [current] ** 2" in value
    line = lines.index("    capacitance 1 nF")
    hover = client.request("textDocument/hover", {"textDocument": {"uri": uri}, "position": at(line, 16)})
    assert hover["contents"]["value"].startswith("**1 nF** = 1e-09 F")
    nothing = client.request("textDocument/hover", {"textDocument": {"uri": uri}, "position": at(0, 3)})
    assert nothing is None  # a comment


def test_definition_of_an_actuator_and_a_circuit(client):
    path = EXAMPLES / "brief.pzs"
    uri, _ = client.open(path)
    lines = path.read_text().split("\n")
    use = lines.index("    circuit  onoff")
    found = client.request("textDocument/definition", {"textDocument": {"uri": uri}, "position": at(use, 15)})
    assert found == {"uri": uri, "range": {"start": at(lines.index("circuit onoff {"), 8),
                                            "end": at(lines.index("circuit onoff {"), 13)}}
    use = lines.index("    actuator leg")
    found = client.request("textDocument/definition", {"textDocument": {"uri": uri}, "position": at(use, 14)})
    assert found["range"]["start"] == at(lines.index("actuator leg {"), 9)


def test_completion_offers_keywords_and_declared_names(client):
    uri, _ = client.open(EXAMPLES / "brief.pzs")
    result = client.request("textDocument/completion", {"textDocument": {"uri": uri}, "position": at(36, 4)})
    kinds = {item["label"]: item["kind"] for item in result["items"]}
    assert kinds["inertia"] == 14 and kinds["minimize"] == 14  # CompletionItemKind.Keyword
    assert kinds["leg"] == kinds["onoff"] == kinds["step"] == 7  # Class: the declared blocks
    assert kinds["theta"] == 6  # Variable: a state name


def test_a_half_typed_edit_keeps_the_last_tree_for_hover(client, tmp_path):
    text = (EXAMPLES / "brief.pzs").read_text()
    uri, _ = client.open(tmp_path / "typing.pzs", text)
    client.change(uri, 2, text + "\ntask half {\n    actuator")
    assert client.diagnostics(uri)[0]["code"] == "E-syntax"
    line = text.split("\n").index("    capacitance 1 nF")
    hover = client.request("textDocument/hover", {"textDocument": {"uri": uri}, "position": at(line, 16)})
    assert hover["contents"]["value"].startswith("**1 nF**")


def test_completion_words_without_a_tree_are_the_keywords():
    from pzc.editors.keywords import grammar_keywords

    assert [w for w, _ in lsp.completion_words(None)] == list(grammar_keywords())


def test_definition_of_a_gaits_power_block_and_hover_of_a_bad_unit():
    tree = lsp.parse_tree((EXAMPLES / "tripod.pzs").read_text(), "tripod.pzs")
    power, = [b for b in tree.blocks if b.kind == "power"]
    use = next(b for b in tree.blocks if b.kind == "gait").get("power").value.span
    assert lsp.definition_span(tree, use.line, use.column) == power.name.span
    bad = lsp.parse_tree("actuator a { capacitance 1 nFx }", "a.pzs")
    assert lsp.hover_text(bad, 1, 27) == "**1 nFx**: unknown unit 'nFx'"


def median_latency_ms(client: LspClient, path: Path, edits: int) -> float:
    """Median time from a didChange (a comment appended) to its publishDiagnostics."""
    text = path.read_text()
    uri, _ = client.open(path)
    times = []
    for version in range(2, edits + 2):
        t0 = time.perf_counter()
        client.change(uri, version, text + f"\n# edit {version}\n")
        client.diagnostics(uri)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def check_process_ms(path: Path, runs: int) -> float:
    """The reference: median wall time of a whole `pzc check` process on ``path``."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pzc", "check", str(path)], cwd=ROOT, capture_output=True, check=False)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


if __name__ == "__main__":  # the measurement of docs/performance.md
    c = LspClient()
    c.request("initialize", {"processId": None, "rootUri": ROOT.as_uri(), "capabilities": {}})
    c.notify("initialized", {})
    t0 = time.perf_counter()
    c.open(EXAMPLES / "brief.pzs")
    print(f"first didOpen (brief.pzs)  {(time.perf_counter() - t0) * 1e3:7.1f} ms")
    for example in sorted(EXAMPLES.glob("*.pzs")):
        print(f"{example.name:24s} {median_latency_ms(c, example, 15):7.1f} ms")
    c.close()
    print(f"reference: `pzc check examples/brief.pzs` process {check_process_ms(EXAMPLES / 'brief.pzs', 5):7.1f} ms")
