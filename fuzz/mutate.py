"""Seeded mutations of the example specs (examples/*.pzs).

Each input is a pure function of ``(seed, index)``: the same pair always gives the same
bytes, so a failing input is reproduced from the two numbers alone (the runner also saves
the bytes). The operators are the ones issue 11 lists: token and line deletion and
duplication, wrong-dimension units, extreme numbers, unicode, control characters, a BOM,
CRLF, binary garbage, deep nesting in transfer functions, very long files and horizons of
1 and 100,000 steps.
"""
from __future__ import annotations

import random
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

EXTREME_NUMBERS = ("1e308", "1e309", "1e-300", "1e-320", "9223372036854775808",
                   "18446744073709551617", "0", "0.0", "-0", "-1", "-1e308", "1e999",
                   "nan", "NaN", "inf", "-inf", "Infinity", "1" * 400, "0." + "0" * 400 + "1",
                   "2", "1e6", "1e-9", "3.5", ".5", "1.", "1e")
UNITS = ("V", "s", "ms", "us", "rad", "rad/s", "nF", "F", "uF", "kg", "kg*m^2", "N*m/rad",
         "N*m*s/rad", "GOhm", "Ohm", "H", "mH", "J", "uJ", "W", "m", "Hz", "%", "V/s",
         "kg*m^2^2", "s^-1", "s^1e308", "V^0", "m^-9223372036854775808", "bogus", "µs", "Ω")
STRANGE_TEXT = ("é", "µ", "Ω", "ω", "∞", "—", "\u200b", "\u202e", "\u0301", "😀", "\ufeff",
                "\u2028", "\u0085", "\x00", "\x07", "\x0b", "\x0c", "\x1b[31m", "\t", "\r",
                "\\", "\"", "'", "{", "}", "[", "]", "(", ")", ";", ",", "->", "+-", "±", "..",
                "^", "*", "/", "#", "\ud800")
TOKEN = re.compile(r"\s+|[A-Za-z_\u00b5\u03bc\u03a9][\w\u00b5\u03bc\u03a9]*|\d[\d.eE+-]*|\.\d+|->|\+-|\.\.|\S")
NUMBER = re.compile(r"(?<![\w.])(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?(?![\w.])")
UNIT_AFTER_NUMBER = re.compile(r"(?<=\d )([A-Za-zµΩ][\w*/^µΩ-]*)")


@dataclass(frozen=True)
class FuzzInput:
    """One generated spec: where it came from and its bytes (not always valid UTF-8)."""

    seed: int
    index: int
    origin: str  # e.g. "mutate:brief.pzs:number,crlf", "grammar" or "args:lqr --r 0"
    data: bytes
    argv: tuple = ()  # for an argument case: the one command to run ({spec}, {dir} filled in)


@lru_cache(maxsize=1)
def examples() -> tuple[tuple[str, str], ...]:
    return tuple((p.name, p.read_text(encoding="utf-8")) for p in sorted(EXAMPLES.glob("*.pzs")))


def _tokens(text: str) -> list[str]:
    return TOKEN.findall(text)


def delete_token(rng: random.Random, text: str) -> str:
    toks = _tokens(text)
    words = [i for i, t in enumerate(toks) if not t.isspace()]
    if words:
        del toks[rng.choice(words)]
    return "".join(toks)


def duplicate_token(rng: random.Random, text: str) -> str:
    toks = _tokens(text)
    words = [i for i, t in enumerate(toks) if not t.isspace()]
    if words:
        i = rng.choice(words)
        toks.insert(i, toks[i] + rng.choice((" ", "")))
    return "".join(toks)


def swap_tokens(rng: random.Random, text: str) -> str:
    toks = _tokens(text)
    words = [i for i, t in enumerate(toks) if not t.isspace()]
    if len(words) > 1:
        i, j = rng.sample(words, 2)
        toks[i], toks[j] = toks[j], toks[i]
    return "".join(toks)


def delete_line(rng: random.Random, text: str) -> str:
    lines = text.split("\n")
    del lines[rng.randrange(len(lines))]
    return "\n".join(lines)


def duplicate_line(rng: random.Random, text: str) -> str:
    lines = text.split("\n")
    i = rng.randrange(len(lines))
    lines.insert(i, lines[i])
    return "\n".join(lines)


def _replace_match(rng: random.Random, pattern: re.Pattern, text: str, choices) -> str:
    matches = list(pattern.finditer(text))
    if not matches:
        return text
    m = rng.choice(matches)
    return text[:m.start()] + rng.choice(choices) + text[m.end():]


def extreme_number(rng: random.Random, text: str) -> str:
    return _replace_match(rng, NUMBER, text, EXTREME_NUMBERS)


def wrong_unit(rng: random.Random, text: str) -> str:
    return _replace_match(rng, UNIT_AFTER_NUMBER, text, UNITS)


def strange_text(rng: random.Random, text: str) -> str:
    i = rng.randrange(len(text) + 1)
    return text[:i] + rng.choice(STRANGE_TEXT) * rng.choice((1, 1, 2, 50)) + text[i:]


def random_unicode(rng: random.Random, text: str) -> str:
    i = rng.randrange(len(text) + 1)
    noise = "".join(chr(rng.choice((rng.randrange(32, 0x3000), rng.randrange(0x10000, 0x10ffff))))
                    for _ in range(rng.randrange(1, 12)))
    return text[:i] + noise + text[i:]


def truncate(rng: random.Random, text: str) -> str:
    return text[:rng.randrange(len(text) + 1)]


def horizon_steps(rng: random.Random, text: str) -> str:
    """A task's horizon as 1 step, 100,000 steps or an absurd time."""
    choice = rng.choice(("steps 1", "steps 100000", "steps 2", "steps 0", "steps 9223372036854775808",
                         "horizon 1e308 s", "horizon 9223372036854775808 ms", "horizon 100 s",
                         "horizon 1e-300 s", "sample 1e-300 s", "sample 1e308 s", "steps 1e9"))
    pattern = re.compile(r"\b(horizon|steps|sample)\s+[^\n#;]*")
    if not pattern.search(text):
        return text
    return _replace_match(rng, pattern, text, (choice,))


def deep_transfer(rng: random.Random, text: str) -> str:
    """A transfer function nested very deeply: parentheses, signs, powers or sums."""
    depth = rng.choice((50, 500, 2000, 20000, 100000))
    shape = rng.randrange(5)
    if shape == 0:
        expr = "(" * depth + "s" + ")" * depth
    elif shape == 1:
        expr = "-" * depth + "s"
    elif shape == 2:
        expr = "^".join(["s"] + ["2"] * min(depth, 64))
    elif shape == 3:
        expr = "+".join(["s"] * depth)
    else:
        expr = "1/(" + "s*" * min(depth, 400) + "s+1)"
    body = f"transfer {expr} / (s^2 + 14*s + 40350)"
    if "transfer" in text:
        return re.sub(r"transfer[^\n]*", lambda _: body, text, count=1)
    return f"actuator deep {{\n    {body}\n    output V\n    capacitance 1 nF\n}}\n" + text


def long_file(rng: random.Random, text: str) -> str:
    """The file's blocks many times over (names kept: duplicates) or one very long line."""
    if rng.random() < 0.5:
        return text * rng.choice((5, 12, 20, 200, 2000))
    return text + "\n# " + "x" * rng.choice((10_000, 1_000_000)) + "\n"


def many_blocks(rng: random.Random, text: str) -> str:
    """Thousands of distinct (renamed) tasks: a large but well-formed file."""
    tasks = re.findall(r"task\s+\w+\s*\{[^}]*\}", text)
    if not tasks:
        return text
    one = rng.choice(tasks)
    copies = (re.sub(r"task\s+\w+", f"task fuzz_{k}", one, count=1) for k in range(rng.choice((50, 2000))))
    return text + "\n" + "\n".join(copies)


TEXT_OPERATORS = {f.__name__: f for f in (
    delete_token, duplicate_token, swap_tokens, delete_line, duplicate_line, extreme_number,
    wrong_unit, strange_text, random_unicode, truncate, horizon_steps, deep_transfer, long_file,
    many_blocks)}
# Operators that keep the syntax (numbers, units, horizons) weigh more, so that a good share
# of inputs gets past the parser into the semantic checks and the compile path.
WEIGHTS = {"long_file": 0.2, "many_blocks": 0.2, "deep_transfer": 0.5, "truncate": 0.5,
           "extreme_number": 4.0, "wrong_unit": 2.0, "horizon_steps": 2.0}


def _encode(rng: random.Random, text: str) -> tuple[bytes, list[str]]:
    """The text as bytes, sometimes with a BOM, CRLF line ends, lone CRs or raw garbage."""
    data = text.encode("utf-8", errors="surrogatepass")
    done = []
    if rng.random() < 0.05:
        data, _ = b"\xef\xbb\xbf" + data, done.append("bom")
    if rng.random() < 0.05:
        data, _ = data.replace(b"\n", b"\r\n"), done.append("crlf")
    if rng.random() < 0.02:
        data, _ = data.replace(b"\n", b"\r"), done.append("cr")
    if rng.random() < 0.05:
        at = rng.randrange(len(data) + 1)
        garbage = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
        data, _ = data[:at] + garbage + data[at:], done.append("binary")
    if rng.random() < 0.01:
        data, _ = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 4096))), done.append("garbage")
    return data, done


def mutated(seed: int, index: int) -> FuzzInput:
    """Input ``index`` of run ``seed``: one example with 1-3 text operators, then encoding."""
    rng = random.Random(f"pzc-fuzz:{seed}:{index}")
    name, text = rng.choice(examples())
    names = list(TEXT_OPERATORS)
    weights = [WEIGHTS.get(n, 1.0) for n in names]
    applied = []
    for _ in range(rng.choice((1, 1, 1, 2, 2, 3))):
        op = rng.choices(names, weights)[0]
        text = TEXT_OPERATORS[op](rng, text)
        applied.append(op)
    data, encoding = _encode(rng, text)
    return FuzzInput(seed, index, f"mutate:{name}:{','.join(applied + encoding)}", data)


def _example(name: str) -> str:
    return dict(examples())[name]


# The command-line inputs issue 11 lists (each with its spec text): flags and values that
# no spec mutation reaches. Run once per fuzz run, before the generated inputs.
ARGUMENT_CASES = (
    ("table21.pzs", None, ("lqr", "{spec}", "--task", "strict", "--r", "0")),
    ("table21.pzs", None, ("lqr", "{spec}", "--task", "strict", "--r", "-1")),
    ("brief.pzs", None, ("compile", "{spec}", "--plot", "{dir}/x.jpgx")),
    ("brief.pzs", None, ("compile", "{spec}", "--plot", "{dir}/nodir/x.png")),
    ("tripod.pzs", None, ("gait", "{spec}", "--backend", "foo")),
    ("power.pzs", ("loss      600 nJ", "loss      0 J"), ("power", "{spec}", "--name", "thesis")),
    ("power.pzs", ("window    18.2 V .. 19.6 V", "window    48 V .. 50 V"), ("power", "{spec}", "--name", "thesis")),
    ("sensing.pzs", ("steps    25", "steps    30"), ("schedule", "{spec}", "--task", "single")),
)


def argument_cases(seed: int) -> list[FuzzInput]:
    """The fixed command-line cases, numbered before the generated inputs (negative index)."""
    out = []
    for k, (name, edit, argv) in enumerate(ARGUMENT_CASES):
        text = _example(name)
        if edit:
            text = text.replace(*edit, 1)
        changed = f"{edit[1].split()[0]} {' '.join(edit[1].split()[1:])}:" if edit else ""
        out.append(FuzzInput(seed, -1 - k, f"args:{name}:{changed}{' '.join(argv[:1] + argv[2:])}",
                             text.encode("utf-8"), argv))
    return out
