"""Straight-line C from arithmetic on numbers known now and values known at run time: a run-time
value is a Var (a C expression), a known one a float, and every operation on them either folds
(constants with constants, x * 0, x * 1, x + 0) or emits one `const double` line. Running an
algorithm on a mix of the two writes that algorithm specialised to its constants."""

from __future__ import annotations


def literal(x: float) -> str:
    """A C double literal that reads back as exactly x (repr is Python's shortest round trip)."""
    text = repr(float(x))
    if text in ("inf", "-inf", "nan"):
        raise ValueError(f"no finite C literal for {text}")
    return f"({text})" if text.startswith("-") else text


class Code:
    """The lines emitted so far; equal operations on equal operands emit one line (common
    subexpressions are shared before the compiler sees them)."""

    def __init__(self, prefix: str = "t"):
        self.lines: list[str] = []
        self.prefix = prefix
        self._known: dict[str, Var] = {}
        self._operands: list[tuple[str, ...]] = []  # per line, the names it reads

    def var(self, expression: str) -> Var:
        """A run-time input, as the C expression that reads it (e.g. q[0])."""
        return Var(self, expression)

    def emit(self, expression: str, *operands) -> Var:
        if expression not in self._known:
            name = f"{self.prefix}{len(self.lines)}"
            self.lines.append(f"const double {name} = {expression};")
            self._operands.append(tuple(x.name for x in operands if isinstance(x, Var)))
            self._known[expression] = Var(self, name)
        return self._known[expression]

    def needed_lines(self, results) -> list[str]:
        """The lines the results (values) depend on, in order: what was computed and never used
        drops out (a C compiler would warn of it)."""
        wanted = {x.name for x in results if isinstance(x, Var)}
        keep = [False] * len(self.lines)
        for i in range(len(self.lines) - 1, -1, -1):
            if f"{self.prefix}{i}" in wanted:
                keep[i] = True
                wanted.update(self._operands[i])
        return [line for line, kept in zip(self.lines, keep) if kept]

    def call(self, function: str, x) -> float | Var:
        return self.emit(f"{function}({_text(x)})", x)

    def op(self, a, symbol: str, b) -> float | Var:
        a_known, b_known = not isinstance(a, Var), not isinstance(b, Var)
        if a_known and b_known:
            return {"+": a + b, "-": a - b, "*": a * b, "/": a / b}[symbol]
        if symbol == "+":
            if a_known and a == 0.0:
                return b
            if b_known and b == 0.0:
                return a
        elif symbol == "-":
            if b_known and b == 0.0:
                return a
            if a_known and a == 0.0:
                return self.emit(f"-{_text(b)}", b)
        elif symbol == "*":
            if (a_known and a == 0.0) or (b_known and b == 0.0):
                return 0.0  # run-time values are finite: the core refuses non-finite states
            if a_known and abs(a) == 1.0:
                return b if a > 0 else self.op(0.0, "-", b)
            if b_known and abs(b) == 1.0:
                return a if b > 0 else self.op(0.0, "-", a)
        elif symbol == "/" and b_known and b == 1.0:
            return a
        return self.emit(f"{_text(a)} {symbol} {_text(b)}", a, b)


def _text(x) -> str:
    return x.name if isinstance(x, Var) else literal(x)


class Var:
    """A double known only at run time, named in the C code."""

    __slots__ = ("code", "name")

    def __init__(self, code: Code, name: str):
        self.code, self.name = code, name

    def __add__(self, other):
        return self.code.op(self, "+", other)

    def __radd__(self, other):
        return self.code.op(other, "+", self)

    def __sub__(self, other):
        return self.code.op(self, "-", other)

    def __rsub__(self, other):
        return self.code.op(other, "-", self)

    def __mul__(self, other):
        return self.code.op(self, "*", other)

    def __rmul__(self, other):
        return self.code.op(other, "*", self)

    def __truediv__(self, other):
        return self.code.op(self, "/", other)

    def __rtruediv__(self, other):
        return self.code.op(other, "/", self)

    def __neg__(self):
        return self.code.op(0.0, "-", self)


def total(terms) -> float | Var:
    """The sum of terms, zeros skipped."""
    result = 0.0
    for term in terms:
        result = result + term
    return result
