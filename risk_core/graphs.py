"""Weighted communication graphs: construction, validation, named families, CSV.

Vehicles are nodes ``0..n-1`` in platoon order. A graph can be given as a
Laplacian, an adjacency matrix, a networkx graph, an edge list or a SPEC
string (``complete:N``, ``path:N``, ``cycle:N``, ``pcycle:N:P``, ``band:N:R``,
``geometric:N:D:SEED``, ``communities:N:B:SEED``, or the path of a CSV edge list
with header ``u,v,weight``).
"""

from __future__ import annotations

import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from risk_core._limits import check_memory, format_bytes
from risk_core._validation import _plain, _short, check_path, check_real, check_seed, parse_integer, parse_number
from risk_core.exceptions import GraphError, InvalidParameterError, ProblemFileError

if TYPE_CHECKING:
    import networkx as nx
    import scipy.sparse as sp

__all__ = [
    "PlatoonGraph",
    "as_graph",
    "graph_from_spec",
    "is_family_spec",
    "read_edge_csv",
    "with_random_weights",
    "write_edge_csv",
]


@dataclass(frozen=True, eq=False)
class PlatoonGraph:
    """An undirected weighted graph on vehicles ``0..n-1``.

    Attributes
    ----------
    n : int
        Number of vehicles.
    edges : ndarray of int, shape (m, 2)
        Edges ``(u, v)`` with ``u < v``, sorted, no duplicates.
    weights : ndarray of float, shape (m,)
        Positive, finite edge weights.
    """

    n: int
    edges: np.ndarray
    weights: np.ndarray

    def __post_init__(self) -> None:
        """Check the fields (O(m), vectorised): built directly, a graph with a NaN weight or a node outside
        ``0..n-1`` used to fail later, in the eigensolver or with an IndexError."""
        n = self.n
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise GraphError(f"n (number of vehicles) must be an integer >= 1, got {_plain(n)!r}")
        try:
            edges = np.asarray(self.edges)
            weights = np.asarray(self.weights, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise GraphError(f"weights must be numbers, got {_short(self.weights)!r}") from None
        if edges.size == 0:
            edges = edges.astype(int).reshape(0, 2)
        if edges.ndim != 2 or edges.shape[1] != 2 or edges.dtype.kind not in "iu":
            raise GraphError(f"edges must be an integer array of shape (m, 2), got {_plain(edges)!r}")
        if weights.shape != (edges.shape[0],):
            raise GraphError(f"weights must have shape ({edges.shape[0]},) (one per edge), got {weights.shape}")
        if edges.size and (edges.min() < 0 or edges.max() >= n or np.any(edges[:, 0] == edges[:, 1])):
            raise GraphError(f"edges must join two different vehicles of 0..{n - 1}, got nodes {edges.min()}.."
                             f"{edges.max()} or a self-loop")
        if not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise GraphError("edge weights must be finite and >= 0 (no NaN or inf)")
        object.__setattr__(self, "n", int(n))
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "weights", weights)

    def laplacian(self) -> np.ndarray:
        """Dense Laplacian ``L = D - W``, shape (n, n)."""
        u, v = self.edges[:, 0], self.edges[:, 1]
        lap = np.zeros((self.n, self.n))
        lap[u, v] = -self.weights  # edges are unique, so plain assignment
        lap[v, u] = -self.weights
        lap[np.diag_indices(self.n)] = self.degrees()
        return lap

    def degrees(self) -> np.ndarray:
        """Weighted degree of every vehicle, shape (n,)."""
        return np.bincount(self.edges.ravel(), weights=np.repeat(self.weights, 2), minlength=self.n)

    def laplacian_sparse(self) -> sp.csr_matrix:
        """Sparse (CSR) Laplacian, shape (n, n)."""
        import scipy.sparse as sp  # here: scipy.sparse costs 0.2 s to import

        u, v = self.edges[:, 0], self.edges[:, 1]
        w = self.weights
        rows = np.concatenate([u, v, u, v])
        cols = np.concatenate([v, u, u, v])
        vals = np.concatenate([-w, -w, w, w])
        return sp.csr_matrix((vals, (rows, cols)), shape=(self.n, self.n))

    def components(self) -> np.ndarray:
        """Connected-component label of every vehicle, shape (n,): 0, 1, ... in the order of their first vehicle.

        Union-find by vectorised hooking and pointer jumping: every round links each edge's two roots
        (the larger to the smaller), so O(log n) rounds of O(m) work suffice on the graphs met here.
        """
        u, v = self.edges[:, 0], self.edges[:, 1]
        parent = np.arange(self.n)
        while True:
            pu, pv = parent[u], parent[v]
            differ = pu != pv
            if not differ.any():
                break
            lo, hi = np.minimum(pu[differ], pv[differ]), np.maximum(pu[differ], pv[differ])
            np.minimum.at(parent, hi, lo)  # hi is a root, or was one: its smallest neighbour root wins
            while True:
                jumped = parent[parent]
                if np.array_equal(jumped, parent):
                    break
                parent = jumped
        return np.unique(parent, return_inverse=True)[1].reshape(self.n)

    def edge_list(self) -> list[tuple[int, int, float]]:
        """Edges as ``[(u, v, weight), ...]``."""
        return [(int(a), int(b), float(w)) for (a, b), w in zip(self.edges, self.weights)]

    def to_networkx(self) -> nx.Graph:
        """The graph as ``networkx.Graph`` with a ``weight`` attribute."""
        import networkx as nx  # here: networkx costs 0.2 s to import

        g = nx.Graph()
        g.add_nodes_from(range(self.n))
        g.add_weighted_edges_from(self.edge_list())
        return g


def _from_edges(n: int, triples: list[tuple[object, object, object]], *, where: list[str] | None = None,
                error: type[InvalidParameterError] = GraphError) -> PlatoonGraph:
    """Validate ``(u, v, weight)`` triples; ``where[i]`` locates entry i in messages."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise error(f"n (number of vehicles) must be an integer >= 2, got {_plain(n)!r}")
    seen: dict[tuple[int, int], str] = {}
    edges, weights = [], []
    for i, (u, v, w) in enumerate(triples):
        at = where[i] if where else f"edges entry {i + 1}"
        for name, node in (("u", u), ("v", v)):
            if isinstance(node, bool) or not isinstance(node, (int, np.integer)):
                raise error(f"{at}: node {name}={_plain(node)!r} must be an integer in 0..{n - 1}")
            if not 0 <= node < n:
                raise error(f"{at}: node {name}={_plain(node)!r} is outside 0..{n - 1}")
        if u == v:
            raise error(f"{at}: self-loop at node {u}; self-loops are not allowed")
        if isinstance(w, bool) or not isinstance(w, (int, float, np.integer, np.floating)):
            raise error(f"{at}: weight {_plain(w)!r} must be a number")
        w = float(w)
        if not math.isfinite(w) or w < 0:
            raise error(f"{at}: weight {w!r} must be finite and >= 0")
        key = (int(min(u, v)), int(max(u, v)))
        if key in seen:
            raise error(f"{at}: duplicate edge {key} (already given at {seen[key]}); each pair may appear once")
        seen[key] = at
        if w > 0:
            edges.append(key)
            weights.append(w)
    order = sorted(range(len(edges)), key=edges.__getitem__)
    e = np.array([edges[i] for i in order], dtype=int).reshape(-1, 2)
    return PlatoonGraph(int(n), e, np.array([weights[i] for i in order], dtype=float))


def _from_matrix(m: np.ndarray) -> PlatoonGraph:
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise GraphError(f"a graph matrix must be square, got shape {m.shape}")
    if m.shape[0] < 2:
        raise GraphError(f"a graph matrix must be at least 2 x 2 (a platoon has n >= 2 vehicles), got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise GraphError("a graph matrix must contain only finite numbers (no NaN or inf)")
    scale = max(1.0, float(np.abs(m).max()))
    if not np.allclose(m, m.T, rtol=0, atol=1e-12 * scale):
        raise GraphError("a graph matrix must be symmetric (the communication graph is undirected)")
    off = m - np.diag(np.diag(m))
    n = m.shape[0]
    if np.all(off <= 1e-12 * scale) and np.allclose(m.sum(axis=1), 0, rtol=0, atol=1e-9 * scale):
        weights = -off  # a Laplacian
    elif np.all(np.abs(np.diag(m)) <= 1e-12 * scale):
        if np.any(off < 0):
            raise GraphError("adjacency matrix has negative entries; weights must be >= 0")
        weights = off
    else:
        raise GraphError("a graph matrix must be a Laplacian (zero row sums, off-diagonal <= 0) "
                         "or an adjacency matrix (zero diagonal, entries >= 0)")
    iu, ju = np.nonzero(np.triu(weights, 1) > 0)
    return _from_edges(n, [(int(a), int(b), float(weights[a, b])) for a, b in zip(iu, ju)])


def as_graph(graph: object, *, n: int | None = None) -> PlatoonGraph:
    """Coerce any supported description of a graph into a :class:`PlatoonGraph`.

    Parameters
    ----------
    graph : PlatoonGraph, ndarray, scipy sparse matrix, networkx.Graph, list or str
        A Laplacian or adjacency matrix (shape (n, n)); a networkx graph with
        nodes ``0..n-1`` (edge attribute ``weight``, default 1); an edge list of
        ``(u, v)`` or ``(u, v, weight)``; or a SPEC string (see :func:`graph_from_spec`).
    n : int, optional
        Number of vehicles for an edge list; default ``max node + 1``.

    Returns
    -------
    PlatoonGraph

    Raises
    ------
    GraphError
        On self-loops, duplicate edges, negative or non-finite weights, nodes
        outside ``0..n-1`` or a malformed matrix.

    Examples
    --------
    The same weighted path ``0 -1- 1 -2- 2`` given as a Laplacian, an adjacency matrix, an edge list
    (a missing weight is 1) and a networkx graph:

    >>> import numpy as np
    >>> import networkx as nx
    >>> lap = np.array([[1.0, -1.0, 0.0], [-1.0, 3.0, -2.0], [0.0, -2.0, 2.0]])
    >>> adjacency = np.diag(np.diag(lap)) - lap
    >>> nxg = nx.Graph([(0, 1, {"weight": 1.0}), (1, 2, {"weight": 2.0})])
    >>> graphs = [as_graph(x) for x in (lap, adjacency, [(0, 1), (1, 2, 2.0)], nxg)]
    >>> [bool(np.array_equal(g.laplacian(), lap)) for g in graphs]
    [True, True, True, True]
    >>> g = graphs[0]
    >>> g.n, g.edges.tolist(), g.weights.tolist()
    (3, [[0, 1], [1, 2]], [1.0, 2.0])

    A SPEC string names a family (:func:`graph_from_spec`); ``n`` adds isolated trailing vehicles to an
    edge list:

    >>> as_graph("band:6:2").edges.shape, as_graph([(0, 1)], n=3).n
    ((9, 2), 3)
    """
    if isinstance(graph, PlatoonGraph):
        return graph
    if isinstance(graph, (str, Path)):
        return graph_from_spec(str(graph))
    nx = sys.modules.get("networkx")  # a networkx graph exists only if networkx was imported
    if nx is not None and isinstance(graph, nx.Graph):
        if graph.is_directed() or graph.is_multigraph():
            raise GraphError("the networkx graph must be a simple undirected nx.Graph")
        count = graph.number_of_nodes() if n is None else n
        if set(graph.nodes) - set(range(count)):
            raise GraphError(f"networkx graph nodes must be the integers 0..{count - 1}, got {sorted(graph.nodes, key=str)!r}")
        return _from_edges(count, [(u, v, d.get("weight", 1.0)) for u, v, d in graph.edges(data=True)])
    sparse = sys.modules.get("scipy.sparse")  # a sparse matrix exists only if scipy.sparse was imported
    if sparse is not None and sparse.issparse(graph):
        return _from_matrix(graph.toarray().astype(float))
    if isinstance(graph, np.ndarray) and graph.ndim == 2 and graph.shape[0] == graph.shape[1]:
        # a 2x2 array is read as a matrix when symmetric, else as an edge list of two (u, v) rows
        if graph.shape[0] != 2 or np.array_equal(graph, graph.T, equal_nan=True):  # NaN: the matrix check says so
            return _from_matrix(graph.astype(float))
    if isinstance(graph, (list, tuple, np.ndarray)):
        triples = []
        for i, item in enumerate(graph):
            try:
                item = tuple(item.tolist() if isinstance(item, np.ndarray) else item)
            except TypeError:
                raise GraphError(f"edges entry {i + 1}: expected (u, v) or (u, v, weight), got {_plain(item)!r}") from None
            if len(item) == 2:
                item = (*item, 1.0)
            if len(item) != 3:
                raise GraphError(f"edges entry {i + 1}: expected (u, v) or (u, v, weight), got {item!r}")
            triples.append(tuple(int(x) if isinstance(x, np.integer) else x for x in item))
        if n is None:
            nodes = [x for t in triples for x in t[:2] if isinstance(x, (int, np.integer)) and not isinstance(x, bool)]
            if not triples:
                raise GraphError("an empty edge list has no vehicles; give at least one edge (u, v) or (u, v, weight), "
                                 "or n= for a platoon without links")
            n = max(max(nodes) + 1, 2) if nodes else 2  # no integer node: the node check below says so
        return _from_edges(n, triples)
    raise GraphError(f"cannot interpret {type(graph).__name__} as a graph; give a Laplacian, an adjacency matrix, "
                     "a networkx graph, an edge list or a SPEC string")


_EDGE_BYTES = 80  # per edge while a named family is built (int64 pairs, their sort, the weights)
_CSV_TEXT_BYTES = 40  # per byte of a CSV file: its text, its lines and the parsed arrays
_CSV_ROW_BYTES = 1000  # per CSV row while it is parsed and validated row by row (Python objects)

_SPEC_HELP = ("allowed: complete:N, path:N, cycle:N, pcycle:N:P (P even), band:N:R, geometric:N:D:SEED, "
              "communities:N:B:SEED, or the path of a CSV edge list with header u,v,weight")


def _spec_int(spec: str, text: str, name: str, low: int, high: int | None = None) -> int:
    try:
        value = parse_integer(text, name)
    except InvalidParameterError:
        raise GraphError(f"graph SPEC {_short(spec)!r}: {name} must be an integer, got {_short(text)!r} "
                         "(ASCII digits)") from None
    if value < low or (high is not None and value > high):
        rng = f">= {low}" if high is None else f"in {low}..{high}"
        raise GraphError(f"graph SPEC {_short(spec)!r}: {name} must be {rng}, got {value}")
    return value


_FAMILIES = {"complete": 1, "path": 1, "cycle": 1, "pcycle": 2, "band": 2, "geometric": 3, "communities": 3}
#: Attempts of ``geometric:N:D:SEED`` at a connected graph (see :func:`_geometric_stream`).
GEOMETRIC_TRIES = 100


def _geometric_stream(seed: int, attempt: int) -> np.random.SeedSequence:
    """The random stream of attempt ``attempt`` (0, 1, ...) of ``geometric:N:D:SEED``.

    Attempt 0 is ``SeedSequence(seed)``, the stream of ``default_rng(seed)``; a retry after a
    disconnected draw is the child ``SeedSequence(seed, spawn_key=(attempt,))``, a stream of its own
    for every pair (seed, attempt). (Retrying with seed + 1 made seeds that fall through one graph:
    geometric:60:6:2 to :4 were the graph of seed 5.)
    """
    return np.random.SeedSequence(seed, spawn_key=(attempt,) if attempt else ())


def is_family_spec(spec: str) -> bool:
    """Whether ``spec`` names a graph family (``complete:N`` ...) rather than a CSV edge list.

    Examples
    --------
    >>> is_family_spec("band:20:3"), is_family_spec("weights.csv")
    (True, False)
    """
    return str(spec).strip().split(":")[0].lower() in _FAMILIES


def graph_from_spec(spec: str, *, weight: float = 1.0) -> PlatoonGraph:
    """Build a graph from a SPEC string.

    Parameters
    ----------
    spec : str
        ``complete:N``; ``path:N``; ``cycle:N`` (the ring, N >= 3);
        ``pcycle:N:P``: each vehicle linked to its P nearest vehicles on a ring,
        P/2 on each side (P even, 2 <= P <= N-1; ``pcycle:N:2`` is the ring);
        ``band:N:R``: vehicles at most R positions apart, no wrap-around;
        ``geometric:N:D:SEED``: a random geometric graph (vehicles of a swarm, or a radio
        range): N points uniform in the unit square, linked when closer than the radius
        whose expected mean degree is D (boundary effects included); the points are drawn
        by ``numpy.random.default_rng(SEED)``, and while the graph is disconnected, again
        (attempt k = 1, 2, ..., at most ``GEOMETRIC_TRIES`` in all) from the stream
        ``numpy.random.SeedSequence(SEED, spawn_key=(k,))``, so that distinct seeds give
        distinct graphs;
        ``communities:N:B:SEED``: two communities (a platoon formed from two groups): the
        vehicles ``0..N-1`` are split at random (seeded) into halves of ``N // 2`` and
        ``N - N // 2``, every pair inside a community is linked, and ``B`` random pairs across
        the two are linked (the bridges, ``1 <= B <= (N // 2) (N - N // 2)``); adjacent
        vehicles of different communities have no link unless a bridge joins them;
        otherwise the path of a CSV edge list (see :func:`read_edge_csv`).
    weight : float, default 1.0
        Weight of every edge of a named family (ignored for CSV files).

    Examples
    --------
    >>> graph_from_spec("pcycle:11:10").edges.shape[0] == 55  # the complete graph
    True
    """
    if not isinstance(spec, str):
        raise GraphError(f"a graph SPEC must be a string, got {type(spec).__name__}; {_SPEC_HELP}")
    parts = spec.strip().split(":")  # ' complete:5' as 'complete:5 ' (int() already took the trailing space)
    kind = parts[0].lower()
    families = _FAMILIES
    if kind not in families:
        if spec.lower().endswith(".csv") or _is_file(spec):
            return read_edge_csv(spec)
        raise GraphError(f"unknown graph SPEC {_short(spec)!r}; {_SPEC_HELP}")
    spec = spec.strip()
    if len(parts) != families[kind] + 1:
        raise GraphError(f"graph SPEC {_short(spec)!r} has the wrong number of fields; {_SPEC_HELP}")
    n = _spec_int(spec, parts[1], "N", 3 if kind == "cycle" else 2)
    if kind == "geometric":
        return _geometric(spec, n, parts[2], _spec_int(spec, parts[3], "SEED", 0), weight)
    if kind == "communities":
        n = _spec_int(spec, parts[1], "N", 4)
        bridges = _spec_int(spec, parts[2], "B", 1, (n // 2) * (n - n // 2))
        return _communities(spec, n, bridges, _spec_int(spec, parts[3], "SEED", 0), weight)
    if kind == "pcycle":
        p = _spec_int(spec, parts[2], "P", 2, n - 1)
        if p % 2:
            raise GraphError(f"graph SPEC {_short(spec)!r}: P must be even (P/2 neighbours on each side), got {p}")
        offsets = range(1, p // 2 + 1)
    elif kind == "band":
        offsets = range(1, _spec_int(spec, parts[2], "R", 1, n - 1) + 1)
    else:
        offsets = {"complete": range(1, n), "path": range(1, 2), "cycle": range(1, 2)}[kind]
    ring = kind in ("cycle", "pcycle")
    m = len(offsets) * n - (0 if ring else (offsets[0] + offsets[-1]) * len(offsets) // 2)  # offsets: consecutive
    check_memory(f"graph SPEC {_short(spec)!r} ({m} edges)", _EDGE_BYTES * m)
    _check_family_weight(spec, weight)
    # Each family is a set of offsets k: edges (u, u + k), modulo n on a ring. Valid by construction.
    u = np.concatenate([np.arange(n if ring else n - k) for k in offsets])
    v = np.concatenate([(np.arange(n if ring else n - k) + k) % n for k in offsets])
    key = np.sort(np.minimum(u, v) * n + np.maximum(u, v))
    key = key[np.concatenate([[True], key[1:] != key[:-1]])]  # without the duplicates of small rings
    pairs = np.stack([key // n, key % n], axis=1)
    if weight == 0:
        pairs = pairs[:0]
    return PlatoonGraph(int(n), pairs.astype(int), np.full(len(pairs), float(weight)))


def _is_file(spec: str) -> bool:
    """Whether ``spec`` names an existing file; False for text no file system accepts as a path (too long, NUL)."""
    try:
        return Path(spec).is_file()
    except (OSError, ValueError):
        return False


def _geometric(spec: str, n: int, degree_text: str, seed: int, weight: float) -> PlatoonGraph:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    try:
        degree = parse_number(degree_text, "D")
    except InvalidParameterError:
        degree = math.nan
    if not 0 < degree <= n - 1:
        raise GraphError(f"graph SPEC {_short(spec)!r}: D must be a mean degree in (0, {n - 1}], got {_short(degree_text)!r}")
    check_memory(f"graph SPEC {_short(spec)!r} (about {degree * n / 2:.0f} edges)", _EDGE_BYTES * degree * n)
    # E[degree] = (n - 1) p(r) with p(r) = pi r^2 - 8 r^3 / 3 + r^4 / 2 (r <= 1) for two uniform points
    radius = math.sqrt(degree / (math.pi * (n - 1)))
    for _ in range(100):
        p = math.pi * radius**2 - 8 * radius**3 / 3 + radius**4 / 2
        radius = min(radius * math.sqrt(degree / ((n - 1) * p)), math.sqrt(2.0))
    for attempt in range(GEOMETRIC_TRIES):
        pts = np.random.default_rng(_geometric_stream(seed, attempt)).random((n, 2))
        pairs = cKDTree(pts).query_pairs(radius, output_type="ndarray").astype(int).reshape(-1, 2)
        adj = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        if connected_components(adj, directed=False)[0] == 1:
            order = np.lexsort((pairs[:, 1], pairs[:, 0]))
            return PlatoonGraph(n, pairs[order], np.full(len(pairs), float(weight)))
    raise GraphError(f"graph SPEC {_short(spec)!r}: no connected graph in {GEOMETRIC_TRIES} attempts of seed {seed}; "
                     f"raise the mean degree D (connected graphs need about D >= ln N = {math.log(n):.1f})")


def _check_family_weight(spec: str, weight: object) -> None:
    """The one weight of a named family: a finite number >= 0 (not a bool; 10**400 is not finite)."""
    try:
        ok = check_real("weight", weight) >= 0
    except InvalidParameterError:
        ok = False
    if not ok:
        raise GraphError(f"graph SPEC {_short(spec)!r}: weight {_plain(weight)!r} must be finite and >= 0")


def _communities(spec: str, n: int, bridges: int, seed: int, weight: float) -> PlatoonGraph:
    """Two complete communities on a seeded random split of the vehicles, joined by ``bridges`` random links."""
    check_memory(f"graph SPEC {spec!r} (about {n * n // 4 + bridges} edges)", _EDGE_BYTES * (n * n // 4 + bridges))
    _check_family_weight(spec, weight)
    rng = np.random.default_rng(seed)
    member = np.zeros(n, dtype=bool)
    member[rng.permutation(n)[: n - n // 2]] = True  # True: community B (the larger half)
    u, v = np.triu_indices(n, 1)
    same = member[u] == member[v]
    cross = np.flatnonzero(~same)
    chosen = np.zeros(u.size, dtype=bool)
    chosen[same] = True
    chosen[rng.choice(cross, size=bridges, replace=False)] = True
    pairs = np.stack([u[chosen], v[chosen]], axis=1).astype(int)  # triu order: sorted by (u, v)
    if weight == 0:
        pairs = pairs[:0]
    return PlatoonGraph(int(n), pairs, np.full(len(pairs), float(weight)))


def with_random_weights(graph: PlatoonGraph, low: float = 0.8, high: float = 1.2, *, seed: int | None = 0) -> PlatoonGraph:
    """The same edges with weights drawn uniformly from ``[low, high]`` (seeded).

    Examples
    --------
    >>> g = with_random_weights(graph_from_spec("path:4"), 0.8, 1.2, seed=1)
    >>> bool(((g.weights >= 0.8) & (g.weights <= 1.2)).all()), len(g.weights)
    (True, 3)
    """
    try:
        ok = 0 < check_real("low", low) <= check_real("high", high)
    except InvalidParameterError:
        ok = False
    if not ok:
        raise GraphError(f"random weights need 0 < low <= high, finite; got low={_plain(low)!r}, high={_plain(high)!r}")
    rng = np.random.default_rng(check_seed(seed))
    return PlatoonGraph(graph.n, graph.edges.copy(), rng.uniform(low, high, size=len(graph.weights)))


def read_edge_csv(path: str | Path, *, n: int | None = None) -> PlatoonGraph:
    """Read an edge list with header ``u,v,weight`` (nodes ``0..n-1``, platoon order).

    ``n`` defaults to the largest node + 1. Errors name the file and the line.

    Parameters
    ----------
    path : str or Path
        The CSV file: header ``u,v,weight``, one edge per line; blank lines and lines starting with
        ``#`` are skipped, and an edge of weight 0 is dropped.
    n : int, optional
        Number of vehicles (isolated trailing vehicles have no line of their own).

    Returns
    -------
    PlatoonGraph

    Raises
    ------
    ProblemFileError
        An unreadable file, a missing header or a malformed line (named).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from risk_core import ProblemFileError
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "links.csv"
    ...     _ = path.write_text("u,v,weight\\n# the leader's links\\n0,1,1.5\\n0,2,0.5\\n1,2,1.0\\n")
    ...     g = read_edge_csv(path)
    ...     _ = path.write_text("u,v,weight\\n0,1,1.5\\n1,2,heavy\\n")
    ...     try:
    ...         read_edge_csv(path)
    ...     except ProblemFileError as exc:
    ...         message = str(exc)
    >>> g.n, g.edges.tolist(), g.weights.tolist()
    (3, [[0, 1], [0, 2], [1, 2]], [1.5, 0.5, 1.0])
    >>> message.endswith("links.csv, line 3: weight must be a number, got 'heavy'")
    True
    """
    path = Path(check_path("path", path))
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ProblemFileError(f"cannot read edge list {_short(str(path))!r}: {exc.strerror}") from None
    what = f"reading edge list {str(path)!r} ({format_bytes(size)})"
    check_memory(what, _CSV_TEXT_BYTES * size)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark, as spreadsheet programs write it, is fine
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"cannot read edge list {str(path)!r}: {exc.strerror if isinstance(exc, OSError) else exc}") from None
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    if not lines or [c.strip().lower() for c in next(csv.reader(lines[:1]))] != ["u", "v", "weight"]:
        raise ProblemFileError(f"{path}: the first line must be the header 'u,v,weight'")
    fast = _fast_edge_list(lines[1:], n)
    if fast is not None:
        return fast
    # row by row, to name the first bad line
    check_memory(what, _CSV_ROW_BYTES * size / 8, hint="edge lists with errors are parsed row by row (about 1 kB per row)")
    rows = list(csv.reader(lines))
    triples: list[tuple[int, int, float]] = []
    where: list[str] = []
    for lineno, row in enumerate(rows[1:], start=2):
        if len(row) != 3:
            raise ProblemFileError(f"{path}, line {lineno}: expected 3 fields u,v,weight, got {len(row)}")
        try:
            u, v = parse_integer(row[0], "u"), parse_integer(row[1], "v")
        except InvalidParameterError:
            raise ProblemFileError(f"{path}, line {lineno}: nodes must be integers, got {_short(row[0])!r}, "
                                   f"{_short(row[1])!r}") from None
        try:
            w = parse_number(row[2], "weight")
        except InvalidParameterError:
            raise ProblemFileError(f"{path}, line {lineno}: weight must be a number, got {row[2]!r}") from None
        if not math.isfinite(w):  # name the text: '1e400' read as inf was reported as 'weight inf'
            raise ProblemFileError(f"{path}, line {lineno}: weight {row[2].strip()!r} must be finite and >= 0")
        triples.append((u, v, w))
        where.append(f"{path}, line {lineno}")
    if not triples:
        raise ProblemFileError(f"{path}: no edges after the header")
    count = n if n is not None else max(2, max(max(u, v) for u, v, _ in triples) + 1)
    return _from_edges(count, triples, where=where, error=ProblemFileError)


def _fast_edge_list(body: list[str], n: int | None) -> PlatoonGraph | None:
    """The edge list parsed and validated with numpy, or None when any row is not clean (then the row loop
    of :func:`read_edge_csv` finds it and names its line)."""
    if not body:
        return None
    try:
        data = np.loadtxt(body, delimiter=",", ndmin=1,
                          dtype={"names": ("u", "v", "w"), "formats": (np.int64, np.int64, np.float64)})
    except (ValueError, TypeError):
        return None
    u, v, w = data["u"], data["v"], data["w"]
    count = n if n is not None else max(2, int(max(u.max(), v.max())) + 1)
    if not isinstance(count, (int, np.integer)) or not 2 <= count < 3_000_000_000:  # key = lo * count + hi fits int64
        return None
    if min(u.min(), v.min()) < 0 or max(u.max(), v.max()) >= count or np.any(u == v):
        return None
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        return None
    lo, hi = np.minimum(u, v), np.maximum(u, v)
    order = np.argsort(lo * count + hi, kind="stable")
    key = (lo * count + hi)[order]
    if np.any(key[1:] == key[:-1]):
        return None  # a duplicate edge
    keep = order[w[order] > 0]
    return PlatoonGraph(int(count), np.stack([lo[keep], hi[keep]], axis=1).astype(int), w[keep].astype(float))


def write_edge_csv(graph: PlatoonGraph, path: str | Path) -> None:
    """Write ``graph`` as an edge list with header ``u,v,weight`` (full precision).

    ``path`` must be a path (an int would be taken by ``open`` for a file descriptor: ``True`` wrote to
    standard output and closed it).

    Parameters
    ----------
    graph : graph-like
        Anything :func:`as_graph` accepts.
    path : str or Path
        The file to write (overwritten).

    Examples
    --------
    Weights are written with ``repr``, so :func:`read_edge_csv` reads back the same floats, bit for bit:

    >>> import tempfile
    >>> from pathlib import Path
    >>> import numpy as np
    >>> from risk_core import graph_from_spec, read_edge_csv, with_random_weights
    >>> g = with_random_weights(graph_from_spec("band:6:2"), 0.8, 1.2, seed=1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "band.csv"
    ...     write_edge_csv(g, path)
    ...     header = path.read_text().splitlines()[0]
    ...     back = read_edge_csv(path)
    >>> header, back.n, bool(np.array_equal(back.edges, g.edges)), bool(np.array_equal(back.weights, g.weights))
    ('u,v,weight', 6, True, True)
    """
    graph = as_graph(graph)
    with open(check_path("path", path), "w", encoding="utf-8", newline="") as fh:
        fh.write("u,v,weight\n")
        for u, v, w in graph.edge_list():
            fh.write(f"{u},{v},{w!r}\n")
