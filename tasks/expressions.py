"""A tiny, safe arithmetic language for task-file targets: ``"s/2"``, ``"-w"``, ``"2*w"``.

Task files are data, so a target may name parameters but can never run code.
The text is parsed with :mod:`ast` (Python's own precedence and
associativity, which is ordinary arithmetic) and every node is checked
against a strict whitelist: numbers, parameter names, ``+ - * /``, unary
minus/plus and parentheses.  Calls, attribute access, subscripts, ``**``,
comparisons, strings, ... are rejected *at parse time*, so a bad expression
is reported when the file is loaded, not when the robot is mid-walk.
Nothing is ever passed to ``eval``/``exec``/``compile``; evaluation is a
small recursive walk over the checked tree.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from proprio.errors import ProprioError

__all__ = [
    "MAX_EXPRESSION_CHARS",
    "Expression",
    "ExpressionError",
    "ExpressionSyntaxError",
    "ExpressionValueError",
    "UndefinedNameError",
    "evaluate",
    "parse_expression",
]

#: Longer texts are rejected: targets are short, and this bounds recursion.
MAX_EXPRESSION_CHARS = 200

_BINARY = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
}
_UNARY = {ast.USub: lambda a: -a, ast.UAdd: lambda a: a}

#: Friendly names for constructs people may try, so the message says what to do.
_REJECTED = {
    ast.Call: "function calls are not allowed",
    ast.Attribute: "attribute access is not allowed",
    ast.Subscript: "subscripts are not allowed",
    ast.Compare: "comparisons are not allowed",
    ast.BoolOp: "'and'/'or' are not allowed",
    ast.IfExp: "conditional expressions are not allowed",
    ast.Lambda: "lambdas are not allowed",
    ast.Tuple: "tuples are not allowed (write one number per list entry)",
    ast.List: "lists are not allowed",
}
_OPERATOR_NAMES = {
    ast.Pow: "**",
    ast.Mod: "%",
    ast.FloorDiv: "//",
    ast.MatMult: "@",
    ast.BitAnd: "&",
    ast.BitOr: "|",
    ast.BitXor: "^",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.Invert: "~",
    ast.Not: "not",
}


class ExpressionError(ProprioError, ValueError):
    """An expression cannot be parsed or evaluated; ``expression`` is its text."""

    def __init__(self, message: str, expression: str) -> None:
        super().__init__(message)
        self.expression = expression


class ExpressionSyntaxError(ExpressionError):
    """Not an arithmetic expression of numbers, names, + - * / and parentheses."""


class UndefinedNameError(ExpressionError):
    """The expression names a parameter that is not defined; ``name`` is the first one."""

    def __init__(self, message: str, expression: str, name: str) -> None:
        super().__init__(message, expression)
        self.name = name


class ExpressionValueError(ExpressionError):
    """Evaluation failed: division by zero, or a result that is not finite."""


def _check(node: ast.AST, text: str, names: list[str]) -> None:
    """Raise ExpressionSyntaxError unless ``node`` is in the whitelist; collect names."""
    if isinstance(node, ast.Constant):
        value = node.value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ExpressionSyntaxError(
                f"only numbers and parameter names are allowed, not {value!r}", text
            )
        return
    if isinstance(node, ast.Name):
        if node.id not in names:
            names.append(node.id)
        return
    if isinstance(node, ast.UnaryOp):
        if type(node.op) not in _UNARY:
            op = _OPERATOR_NAMES.get(type(node.op), type(node.op).__name__)
            raise ExpressionSyntaxError(
                f"operator {op!r} is not allowed; use + - * / and parentheses", text
            )
        _check(node.operand, text, names)
        return
    if isinstance(node, ast.BinOp):
        if type(node.op) not in _BINARY:
            op = _OPERATOR_NAMES.get(type(node.op), type(node.op).__name__)
            raise ExpressionSyntaxError(
                f"operator {op!r} is not allowed; use + - * / and parentheses", text
            )
        _check(node.left, text, names)
        _check(node.right, text, names)
        return
    reason = _REJECTED.get(type(node), f"{type(node).__name__} is not allowed")
    raise ExpressionSyntaxError(
        f"{reason}; an expression may use numbers, parameter names, + - * / and parentheses",
        text,
    )


def _evaluate(node: ast.expr, env: Mapping[str, float], text: str) -> float:
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Name):
        return float(env[node.id])
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_evaluate(node.operand, env, text))
    if isinstance(node, ast.BinOp):
        left = _evaluate(node.left, env, text)
        right = _evaluate(node.right, env, text)
        if isinstance(node.op, ast.Div) and right == 0.0:
            raise ExpressionValueError(f"division by zero in {text!r}", text)
        return _BINARY[type(node.op)](left, right)
    raise AssertionError(f"unchecked node {type(node).__name__}")  # _check ran first


@dataclass(frozen=True)
class Expression:
    """A checked expression: its text, the parameter names it uses (in order)."""

    text: str
    names: tuple[str, ...]
    _tree: ast.expr = field(repr=False, compare=False)

    def evaluate(self, env: Mapping[str, float]) -> float:
        """The value with parameter values from ``env``.

        Raises UndefinedNameError for a name not in ``env``, and
        ExpressionValueError for division by zero or a non-finite result.
        """
        for name in self.names:
            if name not in env:
                raise UndefinedNameError(
                    f"unknown parameter {name!r} in {self.text!r}", self.text, name
                )
        try:
            value = _evaluate(self._tree, env, self.text)
        except OverflowError as exc:
            raise ExpressionValueError(f"{self.text!r} overflows", self.text) from exc
        if not math.isfinite(value):
            raise ExpressionValueError(f"{self.text!r} is not finite ({value})", self.text)
        return value


def parse_expression(text: str) -> Expression:
    """Parse and check ``text``; raise ExpressionSyntaxError if it is not allowed."""
    if not isinstance(text, str):
        raise ExpressionSyntaxError(f"an expression is a string, not {text!r}", repr(text))
    stripped = text.strip()
    if not stripped:
        raise ExpressionSyntaxError("empty expression", text)
    if len(stripped) > MAX_EXPRESSION_CHARS:
        raise ExpressionSyntaxError(
            f"expression longer than {MAX_EXPRESSION_CHARS} characters", text
        )
    try:
        tree = ast.parse(stripped, mode="eval")
    except SyntaxError as exc:
        detail = exc.msg if exc.msg else "invalid syntax"
        raise ExpressionSyntaxError(f"bad expression syntax ({detail})", text) from exc
    except (ValueError, RecursionError, MemoryError) as exc:
        raise ExpressionSyntaxError("bad expression syntax", text) from exc
    names: list[str] = []
    _check(tree.body, text, names)
    return Expression(text=stripped, names=tuple(names), _tree=tree.body)


def evaluate(value: float | int | str, env: Mapping[str, float]) -> float:
    """A number as is, or an expression string parsed and evaluated in ``env``."""
    if isinstance(value, bool):
        raise ExpressionSyntaxError(
            f"expected a number or an expression, not {value!r}", repr(value)
        )
    if isinstance(value, int | float):
        return float(value)
    return parse_expression(value).evaluate(env)
