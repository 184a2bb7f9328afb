"""The RS274/NGC language as LinuxCNC reads it: comments, words, # parameters, [ ] expressions
and O-word control flow, turned into a stream of blocks (lines of evaluated words).

What the machine does with a block (G and M codes, motion, offsets) is ``parser``'s business;
this module only reads. It follows LinuxCNC's documentation (docs/src/gcode/overview.adoc,
o-code.adoc) and its interpreter (interp_read.cc, interp_o_word.cc):

* **Parameters.** Numbered ``#1``-``#5602`` (``#1``-``#30`` local to a subroutine call, set from
  its arguments; the others global; unset ones read 0), named ``#<name>`` (local to the
  subroutine, or to the main program) and global ``#<_name>``; reading an unset named parameter
  is an error. Indirection ``##1`` and ``#[expr]``. ``#n = value`` on a line takes effect after
  the whole line is read (so ``#1=2 X#1`` moves to the old ``#1``).
* **Expressions** in ``[ ]`` with LinuxCNC's operators and precedence, from high to low:
  ``**``; ``*`` ``/`` ``MOD``; ``+`` ``-``; ``EQ`` ``NE`` ``GT`` ``GE`` ``LT`` ``LE``; ``AND``
  ``OR`` ``XOR`` (left to right within a level). ``EQ``/``NE`` compare within 1e-6
  (TOLERANCE_EQUAL: LinuxCNC's since its pull request 2525, 0.0001 before). Functions ``ABS
  ACOS ASIN ATAN[y]/[x] COS EXP FIX FUP LN ROUND SIN SQRT TAN EXISTS``, angles in degrees. A
  unary minus or plus may precede any value (``X-#1``, ``X-[...]``, as LinuxCNC reads them).
* **O-words**, numbered ``o100`` or named ``o<name>``: ``sub``/``endsub``/``return`` (with an
  optional value, read back as ``#<_value>``), ``call`` with up to 30 arguments, ``if``/
  ``elseif``/``else``/``endif``, ``while``/``endwhile``, ``do``/``while``, ``repeat``/
  ``endrepeat``, ``break``, ``continue``. A subroutine may be defined anywhere in the file; one
  that is not is looked up as ``DIR/<name>.ngc`` along ``subroutine_path`` (LinuxCNC's
  SUBROUTINE_PATH) and then in the program's own folder.

Every error names the file, line and column. Loops are bounded by the work they make, not by
the wall clock: a program may execute each line of the files it loads once and
``MAX_REPEATED`` lines more (loops, calls); beyond that it is refused as a probable endless
loop. At about 10 us a line that is a few seconds (``benchmarks/bench_check.py``), while a long
straight program is never refused for its length.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from microlathe_sim.errors import MicrolatheError, decode_text

MAX_REPEATED = 500_000
MAX_FILE_LINES = 200_000
"""The longest file read (main program or subroutine file): at about 130 us a line to read,
plan and check for the cut (``benchmarks/bench_check.py``), a program that long takes about
half a minute to check; a longer one is refused at once with its size."""
MAX_CALL_DEPTH = 50
MAX_PARAMETER = 5602
MAX_NESTING = 100
TOLERANCE_EQUAL = 1e-6
FUNCTIONS = ("ABS", "ACOS", "ASIN", "ATAN", "COS", "EXISTS", "EXP", "FIX", "FUP", "LN", "ROUND",
             "SIN", "SQRT", "TAN")
BINARY = (("**", 6), ("*", 5), ("/", 5), ("MOD", 5), ("+", 4), ("-", 4), ("EQ", 3), ("NE", 3),
          ("GT", 3), ("GE", 3), ("LT", 3), ("LE", 3), ("AND", 2), ("OR", 2), ("XOR", 2))
_BINARY_BY_FIRST: dict[str, tuple] = {}
for _op in BINARY:  # the operators by their first character, in BINARY's order ("**" first)
    _BINARY_BY_FIRST[_op[0][0]] = _BINARY_BY_FIRST.get(_op[0][0], ()) + (_op,)
KEYWORDS = ("sub", "endsub", "call", "return", "if", "elseif", "else", "endif", "while",
            "endwhile", "do", "repeat", "endrepeat", "break", "continue")


class ProgramError(MicrolatheError):
    """An NC program error, naming the file, line and column."""


def err(where: str, line: int, col: int, msg: str) -> ProgramError:
    return ProgramError(f"{where}:{line}:{col}: {msg}")


@dataclass
class Block:
    """One executed line: its file, line number and words (letter, value, column)."""

    where: str
    line: int
    words: list[tuple[str, float, int]]
    number: float | None = None  # its N word
    depth: int = 0  # subroutine calls under way (0: the main program)


_STRIPPED: dict[str, list[tuple[int, str]]] = {}
"""Lines already stripped, by their text (a loop's body is read once); emptied when full."""
_STRIPPED_MAX = 4096


def strip_comments(text: str, where: str, lineno: int) -> list[tuple[int, str]]:
    """Characters outside comments (spaces dropped, upper case) with their 1-based columns
    (shared with the cache: read it, do not change it)."""
    done = _STRIPPED.get(text)
    if done is not None:
        return done
    if "(" not in text and ")" not in text and ";" not in text:  # no comment: the fast way
        out = [(col, ch.upper()) for col, ch in enumerate(text, 1) if not ch.isspace()]
    else:
        out = _strip(text, where, lineno)
    if len(_STRIPPED) >= _STRIPPED_MAX:
        _STRIPPED.clear()
    _STRIPPED[text] = out
    return out


def _strip(text: str, where: str, lineno: int) -> list[tuple[int, str]]:
    out, depth, opened = [], 0, 0
    for col, ch in enumerate(text, 1):
        if depth:
            if ch == "(":
                raise err(where, lineno, col, "nested comment")
            if ch == ")":
                depth = 0
            continue
        if ch == "(":
            depth, opened = 1, col
            continue
        if ch == ";":
            break
        if ch == ")":
            raise err(where, lineno, col, "')' without '('")
        if not ch.isspace():
            out.append((col, ch.upper()))
    if depth:
        raise err(where, lineno, opened, "comment not closed")
    return out


class _Line:
    """A cursor over one line's characters, with the evaluation context."""

    def __init__(self, chars, where, lineno, lookup):
        self.s = "".join(c for _, c in chars)
        self.cols = [c for c, _ in chars]
        self.where, self.lineno, self.lookup = where, lineno, lookup
        self.i = 0
        self.word: tuple[str, int] | None = None  # the word being read (letter, index)
        self.depth = 0

    def col(self, i: int | None = None) -> int:
        i = self.i if i is None else i
        if i < len(self.cols):
            return self.cols[i]
        return self.cols[-1] + 1 if self.cols else 1

    def fail(self, msg: str, i: int | None = None) -> ProgramError:
        return err(self.where, self.lineno, self.col(i), msg)

    def peek(self, n: int = 1) -> str:
        return self.s[self.i:self.i + n]

    def done(self) -> bool:
        return self.i >= len(self.s)

    # -- values ----------------------------------------------------------------------------
    def number(self) -> float:
        j = self.i
        while j < len(self.s) and (self.s[j].isdigit() or self.s[j] == "."):
            j += 1
        text = self.s[self.i:j]
        if not text or text.count(".") > 1 or text == ".":
            bad = self.s[self.i:self.i + 8] or "end of line"
            raise self.fail(f"cannot read '{bad}': expected a number, [expression] or #parameter")
        self.i = j
        v = float(text)
        if not math.isfinite(v):
            if self.word is not None:
                raise self.fail(f"word {self.word[0]} has a value too large to be a number "
                                f"({text[:12]}...)", self.word[1])
            raise self.fail(f"value {text[:12]}... too large to be a number", j - len(text))
        return v

    def real(self) -> float:
        """A real value: number, [expression], #parameter, function, or a sign and one."""
        c = self.peek()
        if not c:
            where = self.word[1] if self.word is not None else self.i
            raise self.fail("a value is missing at the end of the line", where)
        self.depth += 1
        if self.depth > MAX_NESTING:
            raise self.fail(f"values nested deeper than {MAX_NESTING} (brackets, signs, "
                            "functions, #)")
        try:
            if c in "+-":
                self.i += 1
                v = self.real()
                return -v if c == "-" else v
            if c == "[":
                return self.expression()
            if c == "#":
                return self.parameter_value()
            if c.isalpha():
                return self.function()
            return self.number()
        finally:
            self.depth -= 1

    def parameter_ref(self) -> int | str:
        """After '#': a parameter's number or its name (lower case, as LinuxCNC)."""
        start = self.i
        self.i += 1  # '#'
        if self.peek() == "<":
            end = self.s.find(">", self.i)
            if end < 0:
                raise self.fail("named parameter without its closing '>'", start)
            name = self.s[self.i + 1:end].lower()
            if not name:
                raise self.fail("empty parameter name #<>", start)
            self.i = end + 1
            return name
        v = self.real()
        n = round(v)
        if abs(v - n) > 1e-4 or not 1 <= n <= MAX_PARAMETER:
            raise self.fail(f"parameter number {v:g} is not a whole number from 1 to "
                            f"{MAX_PARAMETER}", start)
        return n

    def parameter_value(self) -> float:
        start = self.i
        ref = self.parameter_ref()
        return self.lookup(ref, self.col(start))

    def function(self) -> float:
        start = self.i
        name = next((f for f in FUNCTIONS if self.s.startswith(f, self.i)), None)
        if name is None or self.s[self.i + len(name):self.i + len(name) + 1] != "[":
            word = self.s[self.i:self.i + 6]
            raise self.fail(f"cannot read '{word}': expected a number, [expression], #parameter "
                            f"or a function ({', '.join(FUNCTIONS)})", start)
        self.i += len(name)
        if name == "EXISTS":
            return self._exists()
        arg = self.expression()
        if name == "ATAN":
            if self.peek() != "/":
                raise self.fail("ATAN needs the form ATAN[y]/[x]")
            self.i += 1
            if self.peek() != "[":
                raise self.fail("ATAN needs the form ATAN[y]/[x]")
            x = self.expression()
            return math.degrees(math.atan2(arg, x))
        self._check_domain(name, arg, start)
        try:
            out = _FUNCTIONS[name](arg)
        except OverflowError:
            raise self.fail(f"{name} of {arg:g} overflows", start) from None
        return float(out)

    def _exists(self) -> float:
        """EXISTS[#<name>]: 1 if the named parameter is set, else 0."""
        self.i += 1
        if self.peek(2) != "#<":
            raise self.fail("EXISTS needs a named parameter: EXISTS[#<name>]")
        ref = self.parameter_ref()
        if self.peek() != "]":
            raise self.fail("EXISTS[#<name>] not closed by ']'")
        self.i += 1
        return 1.0 if self.lookup(ref, None) is not None else 0.0

    def _check_domain(self, name: str, arg: float, where: int) -> None:
        if name in ("ACOS", "ASIN") and not -1 <= arg <= 1:
            raise self.fail(f"{name} of {arg:g}: outside -1 to 1", where)
        if name == "LN" and arg <= 0:
            raise self.fail(f"LN of {arg:g}: needs a positive value", where)
        if name == "SQRT" and arg < 0:
            raise self.fail(f"SQRT of {arg:g}: needs a value >= 0", where)

    def binary_op(self) -> tuple[str, int] | None:
        for op, prec in _BINARY_BY_FIRST.get(self.s[self.i:self.i + 1], ()):
            if self.s.startswith(op, self.i):
                return op, prec
        return None

    def expression(self) -> float:
        """'[' expression ']' with LinuxCNC's precedence, left to right within a level."""
        open_at = self.i
        self.i += 1
        value = self._climb(1, open_at)
        if self.peek() != "]":
            if self.done():
                raise self.fail("expression not closed by ']'", open_at)
            raise self.fail(f"cannot read '{self.s[self.i:self.i + 6]}' in an expression: "
                            "expected an operator or ']'")
        self.i += 1
        return value

    def _climb(self, min_prec: int, open_at: int) -> float:
        if self.done():
            raise self.fail("expression not closed by ']'", open_at)
        left = self.real()
        while True:
            found = self.binary_op()
            if found is None or found[1] < min_prec:
                return left
            op, prec = found
            at = self.i
            self.i += len(op)
            right = self._climb(prec + 1, open_at)
            left = self._apply(op, left, right, at)

    def _apply(self, op: str, a: float, b: float, at: int) -> float:
        if op in ("/", "MOD") and b == 0:
            raise self.fail(f"division by zero ({a:g} {op} 0)", at)
        try:
            if op == "**":
                if a < 0 and b != int(b):
                    raise self.fail(f"{a:g} ** {b:g}: a negative base needs a whole exponent", at)
                if a == 0 and b < 0:
                    raise self.fail(f"0 ** {b:g}: division by zero", at)
                v = a ** b
            elif op == "MOD":
                v = math.fmod(a, b)
                v = v + abs(b) if v < 0 else v  # LinuxCNC: the result is >= 0
            else:
                v = _plain(op, a, b)
        except OverflowError:
            raise self.fail(f"{a:g} {op} {b:g} overflows", at) from None
        if isinstance(v, complex) or not math.isfinite(v):
            raise self.fail(f"{a:g} {op} {b:g} is not a finite number", at)
        return float(v)


_FUNCTIONS = {"ABS": abs, "ACOS": lambda a: math.degrees(math.acos(a)),
              "ASIN": lambda a: math.degrees(math.asin(a)),
              "COS": lambda a: math.cos(math.radians(a)), "EXP": math.exp,
              "FIX": math.floor, "FUP": math.ceil,
              "ROUND": lambda a: float(math.floor(abs(a) + 0.5)) * (1 if a >= 0 else -1),
              "LN": math.log, "SIN": lambda a: math.sin(math.radians(a)), "SQRT": math.sqrt,
              "TAN": lambda a: math.tan(math.radians(a))}
"""The one-argument functions (ATAN and EXISTS are read on their own); angles in degrees."""


def _plain(op: str, a: float, b: float) -> float:
    """A binary operator other than ** and MOD."""
    return {"*": a * b, "/": a / b if b else 0.0, "+": a + b, "-": a - b,
            "EQ": float(abs(a - b) < TOLERANCE_EQUAL),
            "NE": float(abs(a - b) >= TOLERANCE_EQUAL), "GT": float(a > b),
            "GE": float(a >= b), "LT": float(a < b), "LE": float(a <= b),
            "AND": float(a != 0 and b != 0), "OR": float(a != 0 or b != 0),
            "XOR": float((a != 0) != (b != 0))}[op]


@dataclass
class _OLine:
    idx: int
    key: str  # the o-word's number or name, as text ("100", "<name>")
    keyword: str
    col: int
    args_at: int  # index in the line's characters where the arguments start


@dataclass
class _Source:
    """A file's lines, O-word lines, control-structure matches and subroutines."""

    where: str
    lines: list[str]
    olines: dict[int, _OLine] = field(default_factory=dict)
    match: dict[int, dict] = field(default_factory=dict)
    subs: dict[str, tuple[int, int]] = field(default_factory=dict)  # key -> (sub, endsub) idx


@dataclass
class _Frame:
    source: _Source
    pc: int
    sub_key: str | None
    locals_: dict
    numbered: dict  # saved #1-#30 of the caller
    repeats: dict = field(default_factory=dict)
    return_to: tuple | None = None
    fanuc: list | None = None  # an M98 call: [its O line's index, the passes still to run]


def _oword(chars, where, lineno) -> _OLine | None:
    """The line's O-word (after an optional N word), or None."""
    s = "".join(c for _, c in chars)
    i = 0
    if s.startswith("/"):
        i = 1
    if s[i:i + 1] == "N":
        j = i + 1
        while j < len(s) and (s[j].isdigit() or s[j] == "."):
            j += 1
        i = j
    if s[i:i + 1] != "O":
        return None
    col = chars[i][0]
    key, j = _oword_key(s, i + 1, where, lineno, col)
    low = s[j:].lower()
    if not low and not key.startswith("<"):  # "O1234" alone: a Fanuc-style program number
        return _OLine(0, key, "fanuc", col, j)  # or subprogram (LinuxCNC 2.9 reads both)
    kw = next((w for w in sorted(KEYWORDS, key=len, reverse=True) if low.startswith(w)), None)
    if kw is None:
        what = s[j:j + 10] or "nothing"
        raise err(where, lineno, chars[j][0] if j < len(chars) else col,
                  f"o{key} {what.lower()}: expected one of {', '.join(KEYWORDS)}")
    return _OLine(0, key, kw, col, j + len(kw))


def _inside(f: Path, folder: Path) -> bool:
    """``f`` (a symlink followed) lies inside ``folder``: a subroutine file never reads a
    file elsewhere."""
    try:
        return f.resolve().is_relative_to(folder.resolve())
    except OSError:
        return False


def _strip_quiet(text: str) -> list:
    try:
        return strip_comments(text, "", 0)
    except ProgramError:
        return []


def _oword_key(s: str, j: int, where: str, lineno: int, col: int) -> tuple[str, int]:
    """The o-word's number or <name> at ``s[j:]``, and where it ends."""
    if s[j:j + 1] == "<":
        end = s.find(">", j)
        if end < 0:
            raise err(where, lineno, col, "o-word name without its closing '>'")
        key = "<" + s[j + 1:end].lower() + ">"
        if key == "<>":
            raise err(where, lineno, col, "o<> needs a name")
        return key, end + 1
    k = j
    while k < len(s) and s[k].isdigit():
        k += 1
    if k == j:
        raise err(where, lineno, col, "O needs a number or a <name>")
    if k - j > 9:  # LinuxCNC reads an o-number as an int
        raise err(where, lineno, col, f"o-number {s[j:j + 12]}... has more than 9 digits")
    return str(int(s[j:k])), k


def _scan(source: _Source, lines_chars: list, first_code: int) -> None:
    """Match the file's control structures and find its subroutines (LinuxCNC matches them by
    their o-number); ``first_code`` is the index of the file's first line with a word (an
    ``O1234`` there is the program's number)."""
    scan = _Scanner(source)
    for idx, chars in enumerate(lines_chars):
        if chars is None:
            continue
        ol = _oword(chars, source.where, idx + 1)
        if ol is None:
            continue
        ol.idx = idx
        if ol.keyword == "fanuc" and idx == first_code:
            ol.keyword = "number"
        source.olines[idx] = ol
        getattr(scan, "_" + ol.keyword, scan._other)(ol)
    scan.finish()


_M99 = re.compile(r"M0*99(?![0-9.])")
"""An M99 word in a line's characters (comments stripped, upper case)."""


class _Scanner:
    """:func:`_scan`'s open structures (keyword, its o-line, what it matches), one method an
    o-word keyword."""

    CLOSING = {"sub": "endsub", "if": "endif", "while": "endwhile", "do": "while",
               "repeat": "endrepeat"}

    def __init__(self, source: _Source):
        self.source, self.where = source, source.where
        self.stack: list[tuple[str, _OLine, dict]] = []

    def err(self, ol: _OLine, msg: str) -> ProgramError:
        return err(self.where, ol.idx + 1, ol.col, msg)

    def top(self):
        return self.stack[-1] if self.stack else None

    def close(self, ol: _OLine, opening: str) -> dict:
        top, key = self.top(), ol.key
        if top is None or top[0] != opening or top[1].key != key:
            raise self.err(ol, f"o{key} {ol.keyword} without o{key} {opening}" + (
                f" (o{top[1].key} {top[0]} of line {top[1].idx + 1} is still open)"
                if top else ""))
        self.stack.pop()
        return top[2]

    def _loop_end(self, ol: _OLine, opening: str) -> None:
        info = self.close(ol, opening)
        info["end"] = ol.idx
        self.source.match[info["start"]] = self.source.match[ol.idx] = info

    def _sub(self, ol: _OLine) -> None:
        if any(t[0] == "sub" for t in self.stack):
            raise self.err(ol, f"o{ol.key} sub inside another subroutine (LinuxCNC does not "
                               "nest definitions)")
        self.stack.append(("sub", ol, {"start": ol.idx}))

    def _endsub(self, ol: _OLine) -> None:
        info = self.close(ol, "sub")
        self.source.subs[ol.key] = (info["start"], ol.idx)
        self.source.match[info["start"]] = {"end": ol.idx}

    def _if(self, ol: _OLine) -> None:
        self.stack.append(("if", ol, {"branches": [ol.idx]}))

    def _elseif(self, ol: _OLine) -> None:
        top, key, kw = self.top(), ol.key, ol.keyword
        if top is None or top[0] != "if" or top[1].key != key:
            raise self.err(ol, f"o{key} {kw} without o{key} if")
        if any(self.source.olines[b].keyword == "else" for b in top[2]["branches"]):
            raise self.err(ol, f"o{key} {kw} after o{key} else")
        top[2]["branches"].append(ol.idx)

    _else = _elseif

    def _endif(self, ol: _OLine) -> None:
        info = self.close(ol, "if")
        info["branches"].append(ol.idx)
        for b in info["branches"]:
            self.source.match[b] = info

    def _while(self, ol: _OLine) -> None:
        top = self.top()
        if top is not None and top[0] == "do" and top[1].key == ol.key:
            self._loop_end(ol, "do")
        else:
            self.stack.append(("while", ol, {"start": ol.idx, "kind": "while"}))

    def _endwhile(self, ol: _OLine) -> None:
        self._loop_end(ol, "while")

    def _do(self, ol: _OLine) -> None:
        self.stack.append(("do", ol, {"start": ol.idx, "kind": "do"}))

    def _repeat(self, ol: _OLine) -> None:
        self.stack.append(("repeat", ol, {"start": ol.idx, "kind": "repeat"}))

    def _endrepeat(self, ol: _OLine) -> None:
        self._loop_end(ol, "repeat")

    def _break(self, ol: _OLine) -> None:
        loop = next((t for t in reversed(self.stack) if t[1].key == ol.key
                     and t[0] in ("while", "do", "repeat")), None)
        if loop is None:
            raise self.err(ol, f"o{ol.key} {ol.keyword} outside an o{ol.key} loop")
        self.source.match[ol.idx] = loop[2]

    _continue = _break

    def _return(self, ol: _OLine) -> None:
        if not any(t[0] == "sub" and t[1].key == ol.key for t in self.stack):
            raise self.err(ol, f"o{ol.key} return outside o{ol.key} sub")

    def _fanuc(self, ol: _OLine) -> None:
        """``O100`` past the program's first line: a Fanuc-style subprogram, to its M99."""
        if self.stack:
            raise self.err(ol, f"O{ol.key} (a subprogram) inside o{self.stack[-1][1].key} "
                               f"{self.stack[-1][0]}")
        lines = self.source.lines
        for k in range(ol.idx + 1, len(lines)):
            if "9" in lines[k] and _M99.search("".join(c for _, c in _strip_quiet(lines[k]))):
                if ol.key in self.source.subs:
                    raise self.err(ol, f"O{ol.key} defined twice")
                self.source.subs[ol.key] = (ol.idx, k)
                self.source.match[ol.idx] = {"end": k, "fanuc": True}
                return
        raise self.err(ol, f"O{ol.key} (a subprogram) has no M99 to end it")

    def _number(self, ol: _OLine) -> None:
        """The program's number: nothing to match."""

    def _other(self, ol: _OLine) -> None:
        """call: nothing to match."""

    def finish(self) -> None:
        if self.stack:
            kind, ol, _ = self.stack[-1]
            raise self.err(ol, f"o{ol.key} {kind} is not closed by o{ol.key} "
                               f"{self.CLOSING[kind]} before the end of the file")


class Reader:
    """Executes a program's control flow and yields its blocks.

    ``params`` is shared with the interpreter (``parser``), which keeps the system parameters
    (positions, offsets) up to date in it."""

    def __init__(self, text: str, where: str = "program", *,
                 subroutine_path: list[str | Path] | None = None,
                 problems: list[str] | None = None, max_blocks: int | None = None):
        self.where = where
        self.problems = problems
        self.max_blocks = max_blocks  # None: the lines loaded + MAX_REPEATED
        self.loaded_lines = 0
        self.params: dict[int, float] = {}
        self.globals_: dict[str, float] = {}
        self.subroutine_path = [Path(p) for p in (subroutine_path or [])]
        here = Path(where).parent if where not in ("program", "") else None
        if here is not None:
            self.subroutine_path.append(here)
        self.files: dict[str, _Source] = {}
        self.main = self._load(text, where)
        self.executed = 0
        self.closing_percent = False  # the main file's run ended at its closing '%'
        self.opening_percent = next((ln.strip() == "%" for ln in self.main.lines
                                     if ln.strip()), False)

    # -- sources ------------------------------------------------------------------------------
    def _load(self, text: str, where: str) -> _Source:
        lines = text.splitlines()
        if len(lines) > MAX_FILE_LINES:
            raise ProgramError(f"{where}: {len(lines)} lines, more than the {MAX_FILE_LINES} "
                               "this simulator reads in one file (about half a minute to "
                               "check): split the program into subroutine files")
        self.loaded_lines += len(lines)
        source = _Source(where, lines)
        chars_per_line = []
        percent = 0
        first_code = -1
        for n, raw in enumerate(lines, 1):
            if first_code < 0 and raw.strip() != "%" and _strip_quiet(raw):
                first_code = n - 1
            if raw.strip() == "%":
                percent += 1
                chars_per_line.append(None)
                if percent == 2:
                    source.lines = lines[:n]
                    break
                continue
            if "o" not in raw and "O" not in raw:  # no O-word: nothing to scan (and no
                chars_per_line.append(None)  # character list kept for a long program)
                continue
            try:
                chars_per_line.append(strip_comments(raw, where, n))
            except ProgramError:
                chars_per_line.append(None)  # reported when the line is reached
        _scan(source, chars_per_line, first_code)
        return source

    def _find_sub(self, key: str, source: _Source, col: int, line: int) -> tuple[_Source, int, int]:
        if key in source.subs:
            return (source, *source.subs[key])
        if key in self.main.subs:
            return (self.main, *self.main.subs[key])
        if key.startswith("<"):
            name = key[1:-1]
            if "/" in name or "\\" in name or name.startswith(".") or "\0" in name:
                raise err(source.where, line, col, f"o{key}: a subroutine is named by its file "
                                                   "name alone (no folder, no '/' or '..'), "
                                                   "found in --subroutine-path and the "
                                                   "program's folder")
            for d in self.subroutine_path:
                f = d / f"{name}.ngc"
                if f.is_file() and _inside(f, d):
                    fs = str(f)
                    if fs not in self.files:
                        self.files[fs] = self._load(decode_text(f.read_bytes(), fs, ProgramError),
                                                    fs)
                    sub = self.files[fs]
                    if key not in sub.subs:
                        raise err(source.where, line, col, f"{fs} does not define o{key} sub")
                    return (sub, *sub.subs[key])
            looked = ", ".join(str(d) for d in self.subroutine_path) or "no folders"
            raise err(source.where, line, col, f"unknown subroutine o{key}: not defined in the "
                                               f"file, and no {name}.ngc in {looked} (see "
                                               "--subroutine-path)")
        raise err(source.where, line, col, f"unknown subroutine o{key}: not defined in the file")

    # -- parameters ------------------------------------------------------------------------
    def lookup(self, frame: _Frame, ref, col, line) -> float | None:
        if isinstance(ref, int):
            return self.params.get(ref, 0.0)
        if ref.startswith("_"):
            value = self.globals_.get(ref)
        else:
            value = frame.locals_.get(ref)
        if value is None and col is not None:
            raise err(frame.source.where, line, col, f"named parameter #<{ref}> is not defined")
        return value

    # -- execution -------------------------------------------------------------------------
    def blocks(self) -> Iterator[Block]:
        """The program's blocks, in the order its control flow executes them."""
        return self._run(_Frame(self.main, 0, None, {}, {}), [], None)

    def sub_blocks(self, key: str, where: str, line: int, col: int) -> Iterator[Block]:
        """The blocks of subroutine ``key`` ("100" or "<name>") run once without arguments, as a
        canned cycle reads its profile; the caller's #1-#30 are kept."""
        sub_src, start, _end = self._find_sub(key, self._source_of(where), col, line)
        saved = {n: self.params[n] for n in range(1, 31) if n in self.params}
        sentinel = _Frame(sub_src, len(sub_src.lines), None, {}, {})
        return self._run(_Frame(sub_src, start + 1, key, {}, saved), [sentinel], sentinel)

    def _source_of(self, where: str) -> _Source:
        return self.files.get(where, self.main)

    def numbered_blocks(self, first: float, last: float, where: str, line: int,
                        col: int) -> list[Block]:
        """The blocks from the one numbered N<first> to N<last>, which follow the current line
        (the older G71 P Q form): read here, and skipped by the program's own flow."""
        frame = self._frame
        out: list[Block] = []
        while frame.pc < len(frame.source.lines):
            idx = frame.pc
            frame.pc += 1
            if idx in frame.source.olines:
                raise err(frame.source.where, idx + 1, 1, f"an O-word inside the profile "
                                                          f"N{first:g}-N{last:g}")
            chars = strip_comments(frame.source.lines[idx], frame.source.where, idx + 1)
            block = self._read_block(frame, chars, idx + 1)
            if block is None:
                continue
            if not out and block.number != first:
                raise err(where, line, col, f"the profile must start on the next line, "
                                            f"N{first:g}")
            out.append(block)
            if block.number == last:
                return out
        raise err(where, line, col, f"no line N{last:g} ends the profile N{first:g}-N{last:g}")

    def _run(self, frame: _Frame, stack: list[_Frame], sentinel) -> Iterator[Block]:
        while True:
            self._frame = frame
            src = frame.source
            if frame.pc >= len(src.lines):
                if stack:  # a subroutine file's end without endsub: caught by _scan
                    frame = stack.pop()
                    continue
                return
            idx = frame.pc
            self._count(src, idx + 1)
            raw = src.lines[idx]
            if raw.strip() == "%":
                if self._percent(src, idx, raw):
                    return
                frame.pc += 1
                continue
            try:
                nxt, block = self._execute_line(frame, stack, raw, idx)
            except ProgramError as e:
                if self.problems is None:
                    raise
                self.problems.append(str(e))
                frame.pc = self._past(src, idx)
                continue
            if nxt is not None:  # an O-word line: the frame to go on in
                if nxt is sentinel:
                    return
                frame = nxt
                continue
            frame.pc = idx + 1
            if block is not None:
                yield block

    def _percent(self, src: _Source, idx: int, raw: str) -> bool:
        """A '%' line reached: True if it closes the main file (the run ends there)."""
        if src is self.main and not self.opening_percent:
            raise err(src.where, idx + 1, raw.index("%") + 1,
                      "a '%' line after the file's first line: '%' delimits a file only when "
                      "its first line is one (LinuxCNC: \"Bad character '%' used\")")
        if idx > 0 and src is self.main and any(ln.strip() == "%" for ln in src.lines[:idx]):
            self.closing_percent = True
            return True
        return False

    def _count(self, src: _Source, lineno: int) -> None:
        self.executed += 1
        bound = self.max_blocks if self.max_blocks is not None else \
            self.loaded_lines + MAX_REPEATED
        if self.executed > bound:
            how = "" if self.max_blocks is not None else \
                f" (the {self.loaded_lines} lines of its files and {MAX_REPEATED} more)"
            raise err(src.where, lineno, 1, f"more than {bound} lines executed{how}: "
                                            "an endless loop? (the program is refused)")

    def _execute_line(self, frame: _Frame, stack: list[_Frame], raw: str,
                      idx: int) -> tuple[_Frame | None, Block | None]:
        """Line ``idx``: an O-word's step (the frame to go on in) or a block (None if empty)."""
        lineno = idx + 1
        src = frame.source
        chars = strip_comments(raw, src.where, lineno)
        ol = src.olines.get(idx)
        if ol is not None:
            return self._oword_step(frame, stack, ol, chars, lineno), None
        block = self._read_block(frame, chars, lineno)
        if block is not None:
            block.depth = len(stack)
            m = [v for k, v, _c in block.words if k == "M"]
            if 99 in m and frame.fanuc is None and not stack:  # M99 in the main program
                block.words = [(k, 2.0 if (k, v) == ("M", 99) else v, c)  # ends it, as
                               for k, v, c in block.words]  # M2 (rs274: PROGRAM_END)
                return None, block
            if 98 in m or 99 in m:
                return self._fanuc_step(frame, stack, block, 98 if 98 in m else 99), None
        return None, block

    def _fanuc_step(self, frame: _Frame, stack: list[_Frame], block: Block,
                    code: int) -> _Frame:
        """M98 P<n> L<k>: subprogram O<n> run k times (default once); M99: the subprogram's
        end, back to the line after its M98 (LinuxCNC 2.9's Fanuc-style calls)."""
        where, lineno = frame.source.where, block.line
        words = {k: (v, c) for k, v, c in block.words}
        others = [k for k in words if k not in "MPLN"] + \
            [f"M{v:g}" for k, v, _c in block.words if k == "M" and v != code]
        col = next(c for k, v, c in block.words if k == "M" and v == code)
        if others:
            raise err(where, lineno, col, f"M{code} with {', '.join(others)} on its line: "
                                          "give them a line of their own")
        if code == 99:
            return self._m99(frame, stack, where, lineno, col)
        return self._m98(frame, stack, words, (where, lineno, col))

    @staticmethod
    def _m99(frame: _Frame, stack: list[_Frame], where: str, lineno: int, col: int) -> _Frame:
        if frame.fanuc is None:
            raise err(where, lineno, col, "M99 in an o-word subroutine: it ends a subprogram "
                                          "called by M98 (or the main program)")
        start, left = frame.fanuc
        if left > 1:  # the next of its L passes
            frame.fanuc = [start, left - 1]
            frame.pc = start + 1
            return frame
        return stack.pop()

    def _m98(self, frame: _Frame, stack: list[_Frame], words: dict, at: tuple) -> _Frame:
        where, lineno, col = at
        if "P" not in words:
            raise err(where, lineno, col, "M98 needs P (the subprogram's O number)")
        p, pcol = words["P"]
        reps, lcol = words.get("L", (1.0, col))
        if p != int(p) or p < 0 or reps != int(reps) or not 1 <= reps <= 1_000_000:
            raise err(where, lineno, pcol if p != int(p) or p < 0 else lcol,
                      "M98 P and L must be whole numbers (L 1 to 1000000)")
        if len(stack) >= MAX_CALL_DEPTH:
            raise err(where, lineno, col, f"calls nested deeper than {MAX_CALL_DEPTH} "
                                          "(endless recursion?)")
        key = str(int(p))
        sub_src, start, _end = self._find_sub(key, frame.source, pcol, lineno)
        if not sub_src.match.get(start, {}).get("fanuc"):
            raise err(where, lineno, pcol, f"M98 P{key}: o{key} is an o-word subroutine: "
                                           f"call it with o{key} call")
        frame.pc = lineno  # back to the line after the M98 (line numbers are 1-based)
        stack.append(frame)
        return _Frame(sub_src, start + 1, key, {}, {}, fanuc=[start, int(reps)])

    @staticmethod
    def _past(src: _Source, idx: int) -> int:
        """Where to go on after an error on line idx: past the block an O-word in error opens
        (its condition read as false), so one error is reported once."""
        ol = src.olines.get(idx)
        m = src.match.get(idx)
        if ol is None or m is None:
            return idx + 1
        if ol.keyword in ("if", "elseif"):
            return m["branches"][-1] + 1
        if ol.keyword in ("while", "repeat", "do") and "end" in m and m["start"] == idx:
            return m["end"] + 1
        return idx + 1

    def _line(self, frame: _Frame, chars, lineno) -> _Line:
        return _Line(chars, frame.source.where, lineno,
                     lambda ref, col: self.lookup(frame, ref, col, lineno))

    def _read_block(self, frame, chars, lineno) -> Block | None:
        ln = self._line(frame, chars, lineno)
        if ln.peek() == "/":  # block delete: the switch is off, the line runs
            ln.i += 1
        words: list[tuple[str, float, int]] = []
        pending: list[tuple[int | str, float]] = []
        first = True
        number = None
        while not ln.done():
            c = ln.peek()
            at = ln.i
            if c == "#":
                ref = ln.parameter_ref()
                if ln.peek() != "=":
                    raise ln.fail("a parameter alone on a line must be set: #n = value", at)
                ln.i += 1
                pending.append((ref, ln.real()))
            elif c.isalpha():
                ln.i += 1
                if c == "N":
                    if not first:
                        raise ln.fail("a line number N must come first on its line", at)
                    number = ln.number()
                else:
                    if ln.done():
                        raise ln.fail(f"word {c} without a value", at)
                    ln.word = (c, at)
                    words.append((c, ln.real(), ln.col(at)))
                    ln.word = None
            else:
                bad = ln.s[at:at + 8]
                raise ln.fail(f"cannot read '{bad}': expected a word such as G1 or X0.5", at)
            first = False
        for ref, value in pending:  # after the whole line is read (LinuxCNC)
            self._set(frame, ref, value)
        if not words:
            return None
        return Block(frame.source.where, lineno, words, number)

    def _set(self, frame: _Frame, ref, value: float) -> None:
        if isinstance(ref, int):
            self.params[ref] = value
        elif ref.startswith("_"):
            self.globals_[ref] = value
        else:
            frame.locals_[ref] = value

    def _args(self, frame, chars, ol, lineno) -> list[float]:
        ln = self._line(frame, chars, lineno)
        ln.i = ol.args_at
        out = []
        while not ln.done():
            if ln.peek() != "[":
                raise ln.fail(f"o{ol.key} {ol.keyword}: arguments are [expressions]")
            out.append(ln.expression())
        return out

    def _cond(self, frame, chars, ol, lineno) -> float:
        args = self._args(frame, chars, ol, lineno)
        if len(args) != 1:
            raise err(frame.source.where, lineno, ol.col,
                      f"o{ol.key} {ol.keyword} needs one [condition]")
        return args[0]

    def _oword_step(self, frame: _Frame, stack: list[_Frame], ol: _OLine, chars,
                    lineno) -> _Frame:
        """An O-word line executed: the frame to go on in (its ``pc`` set)."""
        step = _O_STEPS[ol.keyword]
        return step(self, frame, stack, ol, chars, lineno)

    def _o_number(self, frame, stack, ol, chars, lineno) -> _Frame:
        frame.pc = ol.idx + 1  # the program's number: read, nothing to do
        return frame

    def _o_sub(self, frame, stack, ol, chars, lineno) -> _Frame:
        frame.pc = frame.source.match[ol.idx]["end"] + 1  # a definition is skipped there
        return frame

    def _o_return(self, frame, stack, ol, chars, lineno) -> _Frame:
        """endsub / return: the value returned, #1-#30 of the caller restored."""
        args = self._args(frame, chars, ol, lineno)
        if frame.sub_key is None:
            raise err(frame.source.where, lineno, ol.col, f"o{ol.key} {ol.keyword} reached "
                                                          "outside a call")
        self.globals_["_value"] = args[0] if args else 0.0
        self.globals_["_value_returned"] = 1.0 if args else 0.0
        for n in range(1, 31):
            if n in frame.numbered:
                self.params[n] = frame.numbered[n]
            else:
                self.params.pop(n, None)
        return stack.pop()

    def _o_call(self, frame, stack, ol, chars, lineno) -> _Frame:
        where = frame.source.where
        args = self._args(frame, chars, ol, lineno)
        if len(args) > 30:
            raise err(where, lineno, ol.col, "a call takes at most 30 arguments")
        if len(stack) >= MAX_CALL_DEPTH:
            raise err(where, lineno, ol.col, f"calls nested deeper than {MAX_CALL_DEPTH} "
                                             "(endless recursion?)")
        sub_src, start, _end = self._find_sub(ol.key, frame.source, ol.col, lineno)
        saved = {n: self.params[n] for n in range(1, 31) if n in self.params}
        for n in range(1, 31):
            self.params.pop(n, None)
        for n, v in enumerate(args, 1):
            self.params[n] = v
        frame.pc = ol.idx + 1
        stack.append(frame)
        self.globals_["_value_returned"] = 0.0
        return _Frame(sub_src, start + 1, ol.key, {}, saved)

    def _o_if(self, frame, stack, ol, chars, lineno) -> _Frame:
        frame.pc = self._branch(frame, frame.source.match[ol.idx], 0, lineno, chars)
        return frame

    def _o_else(self, frame, stack, ol, chars, lineno) -> _Frame:
        frame.pc = frame.source.match[ol.idx]["branches"][-1] + 1  # a branch ran: leave
        return frame

    def _o_next(self, frame, stack, ol, chars, lineno) -> _Frame:
        """endif, do: on to the next line."""
        frame.pc = ol.idx + 1
        return frame

    def _o_while(self, frame, stack, ol, chars, lineno) -> _Frame:
        m = frame.source.match[ol.idx]
        if m["kind"] == "do":  # the end of a do loop
            frame.pc = m["start"] + 1 if self._cond(frame, chars, ol, lineno) else ol.idx + 1
        else:
            frame.pc = ol.idx + 1 if self._cond(frame, chars, ol, lineno) else m["end"] + 1
        return frame

    def _o_endwhile(self, frame, stack, ol, chars, lineno) -> _Frame:
        frame.pc = frame.source.match[ol.idx]["start"]
        return frame

    def _o_repeat(self, frame, stack, ol, chars, lineno) -> _Frame:
        args = self._args(frame, chars, ol, lineno)
        if len(args) != 1:
            raise err(frame.source.where, lineno, ol.col, f"o{ol.key} repeat needs one [count]")
        count = round(args[0])
        frame.repeats[ol.idx] = count
        frame.pc = ol.idx + 1 if count > 0 else frame.source.match[ol.idx]["end"] + 1
        return frame

    def _o_endrepeat(self, frame, stack, ol, chars, lineno) -> _Frame:
        m = frame.source.match[ol.idx]
        left = frame.repeats.get(m["start"], 1) - 1
        frame.repeats[m["start"]] = left
        frame.pc = m["start"] + 1 if left > 0 else ol.idx + 1
        return frame

    def _o_break(self, frame, stack, ol, chars, lineno) -> _Frame:
        m = frame.source.match[ol.idx]
        frame.repeats.pop(m["start"], None)
        frame.pc = m["end"] + 1
        return frame

    def _o_continue(self, frame, stack, ol, chars, lineno) -> _Frame:
        m = frame.source.match[ol.idx]
        frame.pc = m["end"] if m["kind"] in ("repeat", "do") else m["start"]
        return frame

    def _branch(self, frame, m, k, lineno, chars) -> int:
        """The line to go on from, having evaluated the chain's branches from the k-th."""
        src = frame.source
        branches = m["branches"]
        for b in branches[k:]:
            ol = src.olines[b]
            if ol.keyword in ("if", "elseif"):
                bchars = (chars if b + 1 == lineno else
                          strip_comments(src.lines[b], src.where, b + 1))
                if self._cond(frame, bchars, ol, b + 1):
                    return b + 1
            else:  # else or endif
                return b + 1
        return branches[-1] + 1


_O_STEPS = {"sub": Reader._o_sub, "fanuc": Reader._o_sub, "number": Reader._o_number,
            "endsub": Reader._o_return, "return": Reader._o_return,
            "call": Reader._o_call, "if": Reader._o_if, "elseif": Reader._o_else,
            "else": Reader._o_else, "endif": Reader._o_next, "while": Reader._o_while,
            "endwhile": Reader._o_endwhile, "do": Reader._o_next, "repeat": Reader._o_repeat,
            "endrepeat": Reader._o_endrepeat, "break": Reader._o_break,
            "continue": Reader._o_continue}
"""Each O-word keyword's step of :meth:`Reader._oword_step`."""
