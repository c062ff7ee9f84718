"""The packed tables: a controller as two flat arrays the kernels read.

A scenario is data. ``lyapmj.scenarios.scenario`` turns it into a robot (geometry) and a
potential (terms); ``Tables`` packs both into one array of floats ``F`` and
one of integers ``I`` that fixed kernels read. No code is generated from a
file: every scenario runs through the same compiled functions.

The layout is declared once, below: each table's name, whether it holds
floats or integers, and its shape in the sizes. The packer writes the tables
in that order, and ``unpack`` (compiled) gives the kernels a ``Tab``: the
sizes, then each table's offset into F or I, by name. A kernel reads entry
(i, j) of table ``segT`` (shape (nseg, nq)) as ``F[t.segT + i * t.nq + j]``.
The kernels take this tuple of integers rather than a tuple of the tables'
views: each array handed from function to function costs a reference count
per call, several times the arithmetic of a margin.
"""

from __future__ import annotations

import copy
from collections import namedtuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

# g of an entry of A(q): A_rc += coef * g(q_arg)
A_CONST, A_COS, A_SIN, A_TAN = 0, 1, 2, 3
KINETIC_CODE = {"quadratic": 0, "abs": 1}
# the control law: u = s(v) (-alpha v - A^T grad P) descending the thesis's
# P = F S (eq. (2.9)) or Khatib's artificial potential field k F + sum phi(rho_i),
# or the attraction's u filtered by a CBF-QP (lyapmj.core.cbf)
LBCS, APF, CBF_QP = 0, 1, 2
LAW_CODE = {"lbcs": LBCS, "apf": APF, "cbf-qp": CBF_QP}

# The sizes, each an integer of the header.
SIZES = {
    "nq": "coordinates q",
    "nv": "velocities v",
    "npts": "points of the robot",
    "nseg": "segments (links) of the robot",
    "nb": "bound margins",
    "nc": "distance margins",
    "m": "margins, nb + nc",
    "na": "attracted axes of F",
    "ne": "non-zero entries of A(q)",
    "kinetic": "the kinetic term: 0 quadratic, 1 sum of |v_j|",
    "nup": "points the potential reads",
    "nus": "segments those points lie on",
    "law": "the law: 0 the thesis's (P = F S), 1 an artificial potential field, 2 a CBF-QP",
}

# The tables, in the order they are packed: name -> (kind, shape, meaning).
TABLES = {
    # the robot: segment i's angle T_i . q + delta_i and length L_i; point k = base_k + Lin_k q + S_k . segments
    "segT": ("f", ("nseg", "nq"), "T: each segment's angle as a sum of coordinates"),
    "segd": ("f", ("nseg",), "delta: each segment's angle offset"),
    "segL": ("f", ("nseg",), "L: each segment's length"),
    "ptS": ("f", ("npts", "nseg"), "S: the segments each point sums"),
    "ptLin": ("f", ("npts", 2, "nq"), "Lin: each point's coordinates linear in q (a platform's x, y)"),
    "ptB": ("f", ("npts", 2), "base: each point's fixed offset"),
    # A(q): entry e adds coef_e * g_e(q[arg_e]) to A[row_e, col_e]
    "acoef": ("f", ("ne",), "each entry's coefficient"),
    "aent": ("i", ("ne", 4), "each entry's (row, col, g, arg)"),
    # bound margins W = s (g(X_f) - c)
    "b_s": ("f", ("nb",), "s: the side"),
    "b_c": ("f", ("nb",), "c: the bound"),
    "b_abs": ("f", ("nb",), "1 where g is |.|"),
    "b_beta": ("f", ("nb",), "beta"),
    "b_idx": ("i", ("nb",), "the feature f (2 k + axis of a point, or 2 npts + a coordinate)"),
    "b_out": ("i", ("nb",), "its place among the margins (report order)"),
    # distance margins W = side / 2 (|d|^2 - r^2), d between the segments of four ends
    "c_mov": ("f", ("nc", 4), "1 where an end moves with a robot point"),
    "c_fix": ("f", ("nc", 4, 2), "each end's fixed position (added to the point's)"),
    "c_side": ("f", ("nc",), "the side (+1 apart, -1 within)"),
    "c_r2": ("f", ("nc",), "r^2"),
    "c_beta": ("f", ("nc",), "beta"),
    "c_pts": ("i", ("nc", 4), "each end's robot point"),
    "c_out": ("i", ("nc",), "its place among the margins"),
    # the attraction F = sum of 1/2 e^2 or |e| over attracted features
    "f_t": ("f", ("na",), "each attracted feature's target"),
    "f_abs": ("f", ("na",), "1 where its share is |e|"),
    "f_idx": ("i", ("na",), "the feature"),
    "alpha": ("f", ("nv",), "alpha: the damping of each velocity"),
    # sparse forms, for the kernels' loops: a point's segments, a segment's coordinates, a point's linear terms
    "mem_off": ("i", ("npts + 1",), "where each point's segments start in mem"),
    "mem": ("i", ("*",), "the segments of each point"),
    "nz_off": ("i", ("nseg + 1",), "where each segment's coordinates start in nz"),
    "nz": ("i", ("*",), "the coordinates of each segment's angle"),
    "lin_off": ("i", ("2 * npts + 1",), "where each point coordinate's linear terms start in lin"),
    "lin": ("i", ("*",), "the coordinates each point coordinate moves with"),
    "use_pt": ("i", ("nup",), "the points the potential reads"),
    "use_seg": ("i", ("nus",), "the segments they lie on"),
    # last, so that another law's gains are a copy, not a packing (``with_law``)
    "law_g": ("f", ("*",), "the law's own gains, in lyapmj.scenarios.controller.CONTROLLERS's order"),
}

# sizes, then the offset of every table (floats into F, ints into I)
Tab = namedtuple("Tab", tuple(SIZES) + tuple(TABLES))
HEAD = len(Tab._fields)


@intrinsic
def _head(typingctx, I):
    """I's first HEAD integers as a tuple, one load each."""
    sig = types.UniTuple(types.int64, HEAD)(I)

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        vals = [builder.load(builder.gep(data, [ir.Constant(ir.IntType(64), k)])) for k in range(HEAD)]
        return context.make_tuple(builder, signature.return_type, vals)
    return sig, codegen


@njit(cache=True, error_model="numpy")
def unpack(I):
    """The sizes and offsets of the packed tables, by name (a ``Tab``)."""
    return Tab(*_head(I))


def _sparse(rows):
    """A CSR pattern: the offsets and the concatenated indices of each row's non-zeros."""
    nz = [np.flatnonzero(r) for r in rows]
    return np.cumsum([0] + [len(x) for x in nz]), np.concatenate([[], *nz])


class Tables:
    """The packed tables of one controller: ``F`` (floats) and ``I`` (ints,
    the header first: sizes and offsets)."""

    def __init__(self, *, chain, a_entries, nv, bounds, circles, attraction, alpha, kinetic):
        T, delta, L, S, lin, base = chain
        nq, npts, nseg = T.shape[1], S.shape[0], T.shape[0]
        b, c, f = bounds, circles, attraction
        mem_off, mem_idx = _sparse(np.asarray(S))
        # the points the potential reads (attracted, bounded or an end of a
        # distance) and the segments they lie on: the controller's path places
        # these alone (a dual arm's bounds read coordinates, not its points)
        feats = [i for i in list(np.ravel(f["idx"])) + list(np.ravel(b["idx"])) if i < 2 * npts]
        use_pt = sorted({int(i) >> 1 for i in feats} | {int(k) for k in np.ravel(c["pts"])})
        use_seg = sorted({int(i) for k in use_pt for i in mem_idx[mem_off[k]:mem_off[k + 1]]})
        nz_off, nz_idx = _sparse(np.asarray(T))
        lin_off, lin_idx = _sparse(np.asarray(lin, dtype=float).reshape(npts * 2, nq))
        tables = {
            "segT": T, "segd": delta, "segL": L, "ptS": S, "ptLin": lin, "ptB": base,
            "acoef": [e[4] for e in a_entries], "aent": [e[:4] for e in a_entries],
            "b_s": b["s"], "b_c": b["c"], "b_abs": b["abs"], "b_beta": b["beta"], "b_idx": b["idx"],
            "b_out": b["out"],
            "c_mov": c["mov"], "c_fix": c["fix"], "c_side": c["side"], "c_r2": c["r2"], "c_beta": c["beta"],
            "c_pts": c["pts"], "c_out": c["out"],
            "f_t": f["t"], "f_abs": f["abs"], "f_idx": f["idx"], "alpha": alpha,
            "mem_off": mem_off, "mem": mem_idx, "nz_off": nz_off, "nz": nz_idx, "lin_off": lin_off, "lin": lin_idx,
            "use_pt": use_pt, "use_seg": use_seg, "law_g": [],
        }
        nb, nc = len(b["s"]), len(c["side"])
        sizes = dict(nq=nq, nv=nv, npts=npts, nseg=nseg, nb=nb, nc=nc, m=nb + nc, na=len(f["t"]),
                     ne=len(a_entries), kinetic=KINETIC_CODE[kinetic], nup=len(use_pt), nus=len(use_seg),
                     law=LAW_CODE["lbcs"])
        head = [sizes[k] for k in SIZES]
        blocks = {"f": [], "i": []}
        ends = {"f": 0, "i": HEAD}
        for name, (kind, shape, _) in TABLES.items():
            a = np.ravel(np.asarray(tables[name], dtype=float if kind == "f" else np.int64))
            want = _size(shape, sizes)
            if want is not None and a.size != want:
                raise ValueError(f"table {name}: {a.size} entries, its shape {shape} says {want}")
            head.append(ends[kind])
            blocks[kind].append(a)
            ends[kind] += a.size
        self.F = np.concatenate(blocks["f"] + [np.zeros(1)])
        self.I = np.concatenate([np.array(head, dtype=np.int64)] + blocks["i"]).astype(np.int64)
        self.nq, self.nv, self.npts, self.nseg, self.m = nq, nv, npts, nseg, sizes["m"]

    def head(self) -> Tab:
        """The sizes and offsets, read in Python."""
        return Tab(*self.I[:HEAD].tolist())

    def with_gains(self, alpha, kinetic) -> "Tables":
        """These tables with other gains (alpha and the kinetic term): the
        controller's tables are its potential's but for them, and a copy
        costs less than packing them again."""
        out = copy.copy(self)
        out.F, out.I = self.F.copy(), self.I.copy()
        at = self.head().alpha
        out.F[at:at + self.nv] = np.asarray(alpha, dtype=float)
        out.I[Tab._fields.index("kinetic")] = KINETIC_CODE[kinetic]
        return out

    def with_law(self, law: str, gains) -> "Tables":
        """These tables with another potential (``LAW_CODE``) and its gains:
        law_g is the last float table, so only F's tail changes."""
        out = copy.copy(self)
        at = self.head().law_g
        out.F = np.concatenate([self.F[:at], np.asarray(gains, dtype=float), np.zeros(1)])
        out.I = self.I.copy()
        out.I[Tab._fields.index("law")] = LAW_CODE[law]
        return out


def _size(shape, sizes):
    """The number of entries a table's declared shape gives (None: any, "*")."""
    n = 1
    for d in shape:
        if d == "*":
            return None
        # a dimension is a number, a size's name, or an expression in them ("2 * npts + 1")
        n *= eval(_DIMS[d], {"__builtins__": {}}, sizes) if isinstance(d, str) else d
    return n


# each declared dimension compiled once (a scenario's tables are packed once per run)
_DIMS = {d: compile(d, "<dimension>", "eval") for _, shape, _ in TABLES.values() for d in shape
         if isinstance(d, str) and d != "*"}
