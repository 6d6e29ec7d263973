"""Python source generated from a CasADi SX Function: the same expression graph, without CasADi's call cost.

A CasADi ``Function`` call from Python costs about 60-100 us whatever the expression, too much for a function
the impact integrator evaluates every time step. :func:`generate_python` walks the SX algorithm of a
Function (its instruction list) and emits two Python functions with the same arguments:

- ``scalar``: plain floats with the ``math`` module (a few microseconds for a few hundred operations);
- ``vector``: numpy broadcasting over array inputs.

Both evaluate every branch of an ``if_else`` (as CasADi does), so the expressions must be domain safe in
both branches (clip before ``sqrt``, ``acos``, ``log``). The tests compare both against the CasADi Function.

With ``invariant=`` (the indices of inputs that stay fixed over many calls, for example the parameters),
a third twin ``bind(*invariant_args)`` evaluates once every instruction that depends on those inputs and
constants only, and returns a float function of the remaining inputs that evaluates only the rest. The
operations and their order are the Function's, so ``bind(...)(...)`` gives the same floats as ``scalar``.

:func:`generate_module_source` writes the ``scalar`` twins of several Functions as the source of a Python
module, to be checked in as a file: numba compiles and caches only functions defined in real files (not
``exec``'d code). Its functions take floats and 1-D float arrays (the vector inputs), use ``math`` only,
and avoid what numba's nopython mode rejects (``float(bool)``: a comparison is ``1.0 if a < b else 0.0``,
the same value); the instructions and their order are the Function's, so they give the floats of
``scalar`` when interpreted, and numba's (no ``fastmath``) when compiled.
"""

from __future__ import annotations

import keyword
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["GeneratedFunction", "generate_module_source", "generate_python"]

# op -> (math format, numpy format); {0}, {1} are the operands.
_OPS: dict[int, tuple[str, str]] = {
    ca.OP_ASSIGN: ("{0}", "{0}"),
    ca.OP_ADD: ("{0} + {1}", "{0} + {1}"),
    ca.OP_SUB: ("{0} - {1}", "{0} - {1}"),
    ca.OP_MUL: ("{0} * {1}", "{0} * {1}"),
    ca.OP_DIV: ("{0} / {1}", "{0} / {1}"),
    ca.OP_NEG: ("-{0}", "-{0}"),
    ca.OP_EXP: ("_m.exp({0})", "_np.exp({0})"),
    ca.OP_LOG: ("_m.log({0})", "_np.log({0})"),
    ca.OP_POW: ("{0} ** {1}", "_np.power({0}, {1})"),
    ca.OP_CONSTPOW: ("{0} ** {1}", "_np.power({0}, {1})"),
    ca.OP_SQRT: ("_m.sqrt({0})", "_np.sqrt({0})"),
    ca.OP_SQ: ("{0} * {0}", "{0} * {0}"),
    ca.OP_TWICE: ("2.0 * {0}", "2.0 * {0}"),
    ca.OP_SIN: ("_m.sin({0})", "_np.sin({0})"),
    ca.OP_COS: ("_m.cos({0})", "_np.cos({0})"),
    ca.OP_ASIN: ("_m.asin({0})", "_np.arcsin({0})"),
    ca.OP_ACOS: ("_m.acos({0})", "_np.arccos({0})"),
    ca.OP_ATAN: ("_m.atan({0})", "_np.arctan({0})"),
    ca.OP_LT: ("float({0} < {1})", "_np.less({0}, {1}) * 1.0"),
    ca.OP_LE: ("float({0} <= {1})", "_np.less_equal({0}, {1}) * 1.0"),
    ca.OP_EQ: ("float({0} == {1})", "_np.equal({0}, {1}) * 1.0"),
    ca.OP_NE: ("float({0} != {1})", "_np.not_equal({0}, {1}) * 1.0"),
    ca.OP_NOT: ("float(not {0})", "_np.logical_not({0}) * 1.0"),
    ca.OP_AND: ("float(bool({0}) and bool({1}))", "_np.logical_and({0}, {1}) * 1.0"),
    ca.OP_OR: ("float(bool({0}) or bool({1}))", "_np.logical_or({0}, {1}) * 1.0"),
    ca.OP_FABS: ("abs({0})", "_np.abs({0})"),
    ca.OP_SIGN: ("_sign({0})", "_np.sign({0})"),
    ca.OP_IF_ELSE_ZERO: ("({1} if {0} else 0.0)", "_np.where({0}, {1}, 0.0)"),
    # Exactly the builtins min/max (first operand unless the second is smaller/larger), without their call.
    ca.OP_FMIN: ("({1} if {1} < {0} else {0})", "_np.minimum({0}, {1})"),
    ca.OP_FMAX: ("({1} if {1} > {0} else {0})", "_np.maximum({0}, {1})"),
    ca.OP_INV: ("1.0 / {0}", "1.0 / {0}"),
    ca.OP_TANH: ("_m.tanh({0})", "_np.tanh({0})"),
    ca.OP_ATAN2: ("_m.atan2({0}, {1})", "_np.arctan2({0}, {1})"),
    ca.OP_HYPOT: ("_m.hypot({0}, {1})", "_np.hypot({0}, {1})"),
    ca.OP_LOG1P: ("_m.log1p({0})", "_np.log1p({0})"),
    ca.OP_EXPM1: ("_m.expm1({0})", "_np.expm1({0})"),
}


# The module form (generate_module_source): the scalar templates with ``math`` by name, without the
# float(bool) calls numba rejects (a conditional expression gives the same 1.0 or 0.0), and without the
# outer parentheses of a whole right-hand side (so ruff format leaves the generated file as it is).
_MODULE_OPS: dict[int, str] = {
    **{op: scalar.replace("_m.", "math.") for op, (scalar, _) in _OPS.items()},
    ca.OP_LT: "1.0 if {0} < {1} else 0.0",
    ca.OP_LE: "1.0 if {0} <= {1} else 0.0",
    ca.OP_EQ: "1.0 if {0} == {1} else 0.0",
    ca.OP_NE: "1.0 if {0} != {1} else 0.0",
    ca.OP_NOT: "0.0 if {0} else 1.0",
    ca.OP_AND: "1.0 if {0} and {1} else 0.0",
    ca.OP_OR: "1.0 if {0} or {1} else 0.0",
    ca.OP_SIGN: "math.copysign(1.0, {0}) if {0} != 0.0 else 0.0",  # _sign, inline
    ca.OP_IF_ELSE_ZERO: "{1} if {0} else 0.0",
    ca.OP_POW: "{0}**{1}",  # ruff format's spacing of a power of two names
    ca.OP_CONSTPOW: "{0}**{1}",
    ca.OP_FMIN: "{1} if {1} < {0} else {0}",
    ca.OP_FMAX: "{1} if {1} > {0} else {0}",
}


def _sign(x: float) -> float:
    return math.copysign(1.0, x) if x != 0.0 else 0.0


@dataclass(frozen=True)
class GeneratedFunction:
    """Python twins of an SX Function: ``scalar(*args)`` on floats, ``vector(*args)`` on numpy arrays.

    Arguments follow the Function's inputs; a scalar input is a float (or array), a vector input a sequence
    of floats. Both return a tuple with one value per Function output (scalar outputs only).
    """

    name: str
    source: str
    scalar: Callable[..., tuple]
    vector: Callable[..., tuple]
    #: ``bind(*invariant_args) -> evaluate(*other_args) -> tuple`` (None unless ``invariant`` was given).
    bind: Callable[..., Callable[..., tuple]] | None = None


def _bind_source(function: ca.Function, scalar_inputs: list[bool], invariant: tuple[int, ...]) -> str:
    """Source of ``bind``: invariant instructions in the outer function, the others in a closure.

    In the closure an instruction runs only when it can matter: an operand ``x`` of ``if_else_zero(c, x)``
    is needed only when ``c`` holds, so each instruction gets the conditions common to all its uses
    (conditions computed before it) as a guard, and runs under ``if``. A skipped value only ever feeds an
    ``if_else_zero`` whose condition is false, so the outputs are the same floats.
    """
    fixed = set(invariant)
    slots: dict[int, tuple[str, str]] = {}  # work slot -> (kind, Python operand); kind in const/fixed/varying
    outer: list[str] = []
    inner: list[tuple[str, int, list[tuple[str, str]], str]] = []  # (name, op, operands, line)
    outputs: dict[int, tuple[str, str]] = {}
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        out = function.instruction_output(k)
        ins = function.instruction_input(k)
        name = f"v{k}"
        if op == ca.OP_INPUT:
            i, nz = ins
            source = f"x{i}" if scalar_inputs[i] else f"x{i}[{nz}]"
            if i in fixed:
                outer.append(f"{name} = {source}")
                slots[out[0]] = ("fixed", name)
            else:
                inner.append((name, op, [], f"{name} = {source}"))
                slots[out[0]] = ("varying", name)
        elif op == ca.OP_OUTPUT:
            outputs[out[0]] = slots[ins[0]]
        elif op == ca.OP_CONST:
            slots[out[0]] = ("const", f"({float(function.instruction_constant(k))!r})")
        elif op in _OPS:
            operands = [slots[j] for j in ins]
            line = f"{name} = " + _OPS[op][0].format(*(o[1] for o in operands))
            if any(o[0] == "varying" for o in operands):
                inner.append((name, op, operands, line))
                slots[out[0]] = ("varying", name)
            else:
                outer.append(line)
                slots[out[0]] = ("fixed", name)
        else:
            raise NotImplementedError(f"CasADi operation {op} in {function.name()} has no Python form")
    # A comparison used only as a condition stays a bool (no float() call; the same truth value).
    logical_ops = {ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_NOT, ca.OP_AND, ca.OP_OR}
    as_condition: dict[str, bool] = {o[1]: False for o in outputs.values()}
    for _, op, operands, _ in inner:
        for index, (_, operand) in enumerate(operands):
            condition = (op == ca.OP_IF_ELSE_ZERO and index == 0) or op in {ca.OP_NOT, ca.OP_AND, ca.OP_OR}
            as_condition[operand] = as_condition.get(operand, True) and condition
    for k, (name, op, operands, line) in enumerate(inner):
        if op in logical_ops and as_condition.get(name, False):
            prefix = f"{name} = float("
            inner[k] = (name, op, operands, f"{name} = " + line[len(prefix) : -1])
    position = {entry[0]: k for k, entry in enumerate(inner)}
    guards: dict[str, frozenset[str]] = {o[1]: frozenset() for o in outputs.values() if o[0] == "varying"}
    for name, op, operands, _ in reversed(inner):
        guard = frozenset(c for c in guards.get(name, frozenset()) if position.get(c, -1) < position[name])
        guards[name] = guard
        for index, (kind, operand) in enumerate(operands):
            if kind != "varying":
                continue
            needed = guard
            if op == ca.OP_IF_ELSE_ZERO and index == 1 and operands[0][1] != operand:
                needed = guard | {operands[0][1]}
            guards[operand] = guards[operand] & needed if operand in guards else needed
    literals = sorted({c for g in guards.values() for c in g if c in position}, key=position.get)
    body = [f"{c} = 0.0" for c in literals]
    current: frozenset[str] = frozenset()
    for name, _, _, line in inner:
        guard = guards[name]
        if guard != current:
            current = guard
            if guard:
                body.append("if " + " and ".join(sorted(guard, key=lambda c: position.get(c, -1))) + ":")
        body.append(f"    {line}" if current else line)
    others = ", ".join(f"x{i}" for i in range(function.n_in()) if i not in fixed)
    result = ", ".join(outputs[i][1] for i in range(function.n_out())) + ","
    lines = [f"def bind({', '.join(f'x{i}' for i in invariant)}):"]
    lines.extend(f"    {line}" for line in outer)
    lines.append(f"    def evaluate({others}):")
    lines.extend(f"        {line}" for line in body)
    lines.append(f"        return ({result})")
    lines.append("    return evaluate")
    lines.append("")
    return "\n".join(lines)


def generate_python(function: ca.Function, invariant: tuple[int, ...] = ()) -> GeneratedFunction:
    """Generate :class:`GeneratedFunction` from an SX ``function`` whose outputs are all scalars.

    ``invariant`` lists the indices of the inputs that ``bind`` fixes (see the module docstring).
    """
    if not function.is_a("SXFunction"):
        raise TypeError(f"generate_python needs an SX Function, got {function.class_name()}")
    for i in range(function.n_out()):
        if function.nnz_out(i) != 1:
            raise ValueError(f"output {function.name_out(i)!r} of {function.name()} must be scalar")
    scalar_inputs = [function.nnz_in(i) == 1 for i in range(function.n_in())]
    args = ", ".join(f"x{i}" for i in range(function.n_in()))
    bodies: dict[str, list[str]] = {"scalar": [], "vector": []}
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        out = function.instruction_output(k)
        ins = function.instruction_input(k)
        for mode, body in bodies.items():
            if op == ca.OP_INPUT:
                i, nz = ins
                source = f"x{i}" if scalar_inputs[i] else f"x{i}[{nz}]"
                body.append(f"w{out[0]} = {source}")
            elif op == ca.OP_OUTPUT:
                body.append(f"y{out[0]} = w{ins[0]}")
            elif op == ca.OP_CONST:
                body.append(f"w{out[0]} = {float(function.instruction_constant(k))!r}")
            elif op in _OPS:
                template = _OPS[op][0 if mode == "scalar" else 1]
                operands = [f"w{j}" for j in ins]
                if op == ca.OP_CONSTPOW and mode == "scalar":
                    template = "{0} ** {1}"
                body.append(f"w{out[0]} = " + template.format(*operands))
            else:
                raise NotImplementedError(f"CasADi operation {op} in {function.name()} has no Python form")
    outputs = ", ".join(f"y{i}" for i in range(function.n_out())) + ","
    lines = []
    for mode, body in bodies.items():
        lines.append(f"def {mode}({args}):")
        lines.extend(f"    {line}" for line in body)
        lines.append(f"    return ({outputs})")
        lines.append("")
    if invariant:
        lines.append(_bind_source(function, scalar_inputs, tuple(invariant)))
    source = "\n".join(lines)
    namespace: dict[str, object] = {"_m": math, "_np": np, "_sign": _sign, "inf": math.inf, "nan": math.nan}
    exec(compile(source, f"<generated {function.name()}>", "exec"), namespace)
    return GeneratedFunction(
        name=function.name(),
        source=source,
        scalar=namespace["scalar"],
        vector=namespace["vector"],
        bind=namespace.get("bind"),
    )


def _module_constant(value: float) -> str:
    """Return the Python literal of a constant of the module form (``math.inf``, ``math.nan`` by name)."""
    if math.isnan(value):
        return "math.nan"
    if math.isinf(value):
        return "math.inf" if value > 0.0 else "-math.inf"
    return repr(value)


def _argument_names(function: ca.Function) -> list[str]:
    """Return the Function's input names as Python arguments (``x{i}`` where one is not a safe name)."""
    names = []
    for i in range(function.n_in()):
        name = function.name_in(i)
        unsafe = (
            not name.isidentifier()
            or keyword.iskeyword(name)
            or name == "math"
            or (name[:1] in "wy" and name[1:].isdigit())
            or name in names
        )
        names.append(f"x{i}" if unsafe else name)
    return names


def _module_function(name: str, function: ca.Function) -> list[str]:
    """Return the lines of the module form of ``function`` as the top-level function ``name``."""
    if not function.is_a("SXFunction"):
        raise TypeError(f"generate_module_source needs SX Functions, got {function.class_name()}")
    for i in range(function.n_out()):
        if function.nnz_out(i) != 1:
            raise ValueError(f"output {function.name_out(i)!r} of {function.name()} must be scalar")
    args = _argument_names(function)
    scalar_inputs = [function.nnz_in(i) == 1 for i in range(function.n_in())]
    body = []
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        out = function.instruction_output(k)
        ins = function.instruction_input(k)
        if op == ca.OP_INPUT:
            i, nz = ins
            body.append(f"w{out[0]} = {args[i]}" if scalar_inputs[i] else f"w{out[0]} = {args[i]}[{nz}]")
        elif op == ca.OP_OUTPUT:
            body.append(f"y{out[0]} = w{ins[0]}")
        elif op == ca.OP_CONST:
            body.append(f"w{out[0]} = {_module_constant(float(function.instruction_constant(k)))}")
        elif op in _MODULE_OPS:
            body.append(f"w{out[0]} = " + _MODULE_OPS[op].format(*(f"w{j}" for j in ins)))
        else:
            raise NotImplementedError(f"CasADi operation {op} in {function.name()} has no Python form")
    inputs = ", ".join(args)
    outputs = ", ".join(function.name_out(i) for i in range(function.n_out()))
    result = ", ".join(f"y{i}" for i in range(function.n_out())) if function.n_out() > 1 else "(y0,)"
    return [
        "",
        "",
        f"def {name}({inputs}):",
        f'    """Return ({outputs}) of the CasADi Function ``{function.name()}`` (generated code)."""',
        *(f"    {line}" for line in body),
        f"    return {result}",
    ]


def generate_module_source(functions: Mapping[str, ca.Function], docstring: str = "") -> str:
    """Return the source of a Python module with the ``scalar`` twin of each SX Function, by name.

    Parameters
    ----------
    functions
        Python name -> SX Function whose outputs are all scalars; each becomes the top-level function
        ``name(*inputs)`` (the Function's input names as arguments; a vector input is a 1-D float array or
        sequence) returning the tuple of its outputs, with the Function's instructions in their order.
    docstring
        The module's docstring (what it is, that it is generated, how to regenerate it).

    Returns
    -------
    str
        The module's text: ``import math`` and the functions, no other dependency, plain Python that numba's
        nopython mode compiles (see the module docstring), formatted as ``ruff format`` leaves it.
    """
    for name in functions:
        if not name.isidentifier() or keyword.iskeyword(name) or name == "math":
            raise ValueError(f"{name!r} is not a Python function name")
    lines = []
    if docstring:
        lines += [f'"""{docstring.strip()}', '"""', ""]
    lines.append("import math")
    for name, function in functions.items():
        lines += _module_function(name, function)
    return "\n".join(lines) + "\n"
