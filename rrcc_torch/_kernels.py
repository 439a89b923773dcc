"""Compiled (numba) hot loops of the coding, the Gibbs sampler and the two losses.

Each kernel does what a torch path next to its caller does, as plain loops over a flat batch,
so one action or one update costs a handful of calls instead of dozens of small tensor ops:

* ``grid_indices`` / ``cell_indices`` / ``active_cells``: the coding's features (Eq. 6/7), with
  the same float32 arithmetic as the torch path;
* ``scan``: the sampler's Gibbs scans (Eq. 9 conditionals, Gumbel-max draws from pre-drawn
  noise). The rectangles that shape axis ``n``'s conditional (touching ``n``, containing the
  chain's cell on every other axis) are one AND of per-axis bit sets (``inside_bits``: which
  rectangles contain cell ``c`` of axis ``i``), and their weights go onto the axis's cells
  through a difference array, so a conditional costs O(D · T / 64 + those rectangles + cells on
  the axis); ``ascend`` runs it greedily from several starts;
* ``energy_weights`` (Eq. 8 folded into per-action-feature weights), ``spread`` (Eq. 10's offset
  and width), ``pair_sum`` / ``pair_add`` (``F(s)ᵀ W G(a)`` and its rank-one update, via a dense
  ``G(a)`` so the inner loop vectorises) and ``ngac_step`` (Fig. 3 steps 2-5 in one call);
* ``act``: a policy's whole action (state features, weights, Eq. 10's temperature for
  Q-learning, start, scans, cell centres) as one call of the kernels above, given the draws.

``views`` caches the NumPy views of a module's buffers. ``AVAILABLE`` is False where numba
cannot be imported; the modules then use their torch paths.
"""

from __future__ import annotations

import numpy as np

from rrcc_torch.jit import AVAILABLE  # noqa: F401 - the modules read _kernels.AVAILABLE
from rrcc_torch.jit import njit as _jit

try:  # numba's own count-trailing-zeros intrinsic (an internal module, so a fallback)
    from numba.cpython.unsafe.numbers import trailing_zeros
except ImportError:  # pragma: no cover - only on numba versions that moved it

    @_jit
    def trailing_zeros(x):  # x != 0
        n = 0
        while (x & 1) == 0:
            x >>= 1
            n += 1
        return n


def views(module, *names: str) -> tuple[np.ndarray, ...]:
    """NumPy views of ``module``'s buffers or parameters ``names`` (CPU tensors), cached on the
    module until one of them is replaced or its storage, shape, strides or dtype change (e.g. by
    ``.double()``)."""
    own = module.__dict__
    tensors = [own["_buffers"][n] if n in own["_buffers"] else own["_parameters"][n]
               for n in names]
    layout = [(t.data_ptr(), t.shape, t.stride(), t.dtype) for t in tensors]
    cache = own.setdefault("_numpy_views", {})
    hit = cache.get(names)
    if hit is not None and hit[0] == layout and all(
            a is b for a, b in zip(hit[1], tensors, strict=True)):
        return hit[2]
    arrays = tuple(t.detach().numpy() for t in tensors)
    cache[names] = (layout, tensors, arrays)
    return arrays


@_jit
def grid_indices(x, low, scale, cells, lower, upper, out):  # pragma: no cover - compiled
    """Active feature indices (Eq. 6/7) of ``x [B, d]`` into ``out [B, T]``; False on NaN/inf.
    Each value is rounded to float32 first (a finite float64 beyond float32's range becomes
    ±inf: the boundary cell), as the coding's torch path rounds it."""
    batch, dim = x.shape
    cell = np.empty((batch, dim), dtype=np.int64)
    for b in range(batch):
        for i in range(dim):
            if not np.isfinite(x[b, i]):
                return False
            value = np.float32(x[b, i])
            f = (value - low[i]) * scale[i]  # clamped before the int: no overflow
            if f < 0:
                cell[b, i] = 0
            elif f >= cells[i] - 1:
                cell[b, i] = cells[i] - 1
            else:
                cell[b, i] = int(np.floor(f))
    cell_indices(cell, lower, upper, out)
    return True


@_jit
def active_cells(cells, lower, upper, out):  # pragma: no cover - compiled
    """``out[b, j]`` = rectangle ``j`` contains the input given as grid cells ``cells[b]``."""
    batch, dim = cells.shape
    n_feat = lower.shape[0]
    for b in range(batch):
        for j in range(n_feat):
            inside = True
            for i in range(dim):
                if cells[b, i] < lower[j, i] or cells[b, i] >= upper[j, i]:
                    inside = False
                    break
            out[b, j] = inside


@_jit
def cell_indices(cells, lower, upper, out):  # pragma: no cover - compiled
    """Active feature indices (Eq. 6/7) of inputs given as cells ``[B, d]``: ``j`` where
    rectangle ``j`` contains the input, else ``T + j``."""
    n_feat = lower.shape[0]
    active = np.empty((cells.shape[0], n_feat), dtype=np.bool_)
    active_cells(cells, lower, upper, active)
    for b in range(cells.shape[0]):
        for j in range(n_feat):
            out[b, j] = j if active[b, j] else j + n_feat


@_jit
def outside_counts(cells, lower, upper, out):  # pragma: no cover - compiled
    """``out [B, T + 1]``: on how many axes each row of ``cells [B, D]`` lies outside each
    rectangle; the last column (the torch scan's dummy rectangle) is 0."""
    n_feat, dim = lower.shape
    for b in range(cells.shape[0]):
        for j in range(n_feat):
            count = 0
            for i in range(dim):
                if cells[b, i] < lower[j, i] or cells[b, i] >= upper[j, i]:
                    count += 1
            out[b, j] = count
        out[b, n_feat] = 0


@_jit
def _chain(cell, v_scaled, lower, upper, inside_bits, sensitive_bits, n_cells, noise, b,
           sweeps, greedy, logits):  # pragma: no cover - compiled
    """``sweeps`` systematic scans of one chain, ``cell`` updated in place. The conditional of
    axis ``n`` (Eq. 9) adds the weight of each rectangle that touches the axis
    (``sensitive_bits[n]``) and contains the cell on every other axis (ascending index) on the
    rectangle's interval of the axis, through a difference array over the axis's cells. Those
    rectangles are the bits of ``sensitive_bits[n]``, of the rectangles containing the cells of
    the axes before ``n`` (as this scan set them, folded in as it goes) and of those after it
    (as the scan found them, folded once per scan)."""
    dim = cell.shape[0]
    words = sensitive_bits.shape[1]
    after = np.empty((dim, words), dtype=inside_bits.dtype)  # the axes after n, per word
    before = np.empty(words, dtype=inside_bits.dtype)  # the axes before n, per word
    for sweep in range(sweeps):
        changed = False
        for q in range(words):
            fold = inside_bits.dtype.type(-1)  # every bit set
            for n in range(dim - 1, -1, -1):
                after[n, q] = fold
                fold &= inside_bits[n, cell[n], q]
            before[q] = inside_bits.dtype.type(-1)
        for n in range(dim):
            n_c = n_cells[n]
            for d in range(n_c + 1):
                logits[d] = 0.0
            for q in range(words):
                x = sensitive_bits[n, q] & before[q] & after[n, q]
                while x != 0:
                    k = q * 64 + trailing_zeros(x)
                    w = v_scaled[k]
                    logits[lower[k, n]] += w
                    logits[upper[k, n]] -= w
                    x &= x - 1
            best = -np.inf
            arg = 0
            acc = 0.0
            for d in range(n_c):  # prefix sum of the difference array
                acc += logits[d]
                val = acc
                if not greedy:
                    val += noise[sweep, n, b, d]
                if val > best:
                    best = val
                    arg = d
            if arg != cell[n]:
                changed = True
                cell[n] = arg
            for q in range(words):
                before[q] &= inside_bits[n, cell[n], q]
        if greedy and not changed:
            break


@_jit
def scan(cells, v, scale, lower, upper, inside_bits, sensitive_bits, n_cells, noise, sweeps,
         greedy):  # pragma: no cover - compiled
    """Gibbs scans (Eq. 9) of ``cells [B, D]`` in place, for energy weights ``v [B, T]`` times
    ``scale [B]``; Gumbel-max draws from ``noise [sweeps, D, B, cells]``, or coordinate ascent
    (``greedy``: the conditional maximiser, stopping after a sweep that changes nothing).
    False (nothing done) when a start cell lies off the grid."""
    if not cells_in_grid(cells, n_cells):
        return False
    n_max = noise.shape[3] if noise.shape[0] > 0 else int(n_cells.max())
    logits = np.empty(n_max + 1, dtype=np.float64)
    v_scaled = np.empty(v.shape[1], dtype=v.dtype)
    for b in range(cells.shape[0]):
        for k in range(v.shape[1]):
            v_scaled[k] = v[b, k] * scale[b]
        _chain(cells[b], v_scaled, lower, upper, inside_bits, sensitive_bits, n_cells, noise, b,
               sweeps, greedy, logits)
    return True


@_jit
def ascend(v, starts, lower, upper, inside_bits, sensitive_bits, n_cells, max_sweeps,
           best_cells, best_energy):  # pragma: no cover - compiled
    """Coordinate ascent of ``Σ_k g_k v_k`` from each of ``starts [B, S, D]``; the best end per
    row goes to ``best_cells [B, D]`` and its energy to ``best_energy [B]``. False (nothing
    done) when a start lies off the grid."""
    batch, n_starts, dim = starts.shape
    if not cells_in_grid(starts.reshape((batch * n_starts, dim)), n_cells):
        return False
    words = inside_bits.shape[2]
    logits = np.empty(int(n_cells.max()) + 1, dtype=np.float64)
    no_noise = np.zeros((0, 1, 1, 1), dtype=np.float32)
    cell = np.empty(dim, dtype=starts.dtype)
    for b in range(batch):
        for s in range(n_starts):
            cell[:] = starts[b, s]
            _chain(cell, v[b], lower, upper, inside_bits, sensitive_bits, n_cells, no_noise, 0,
                   max_sweeps, True, logits)
            energy = 0.0
            for q in range(words):  # the rectangles that contain the end cell, ascending
                x = inside_bits[0, cell[0], q]
                for i in range(1, dim):
                    x &= inside_bits[i, cell[i], q]
                while x != 0:
                    energy += v[b, q * 64 + trailing_zeros(x)]
                    x &= x - 1
            if s == 0 or energy > best_energy[b]:  # the first start stands, even if NaN
                best_energy[b] = energy
                best_cells[b] = cell
    return True


@_jit
def cells_in_grid(cells, n_cells):  # pragma: no cover - compiled
    """Whether every row of ``cells [B, D]`` lies on the grid: ``0 <= cells[b, i] < n_cells[i]``."""
    for b in range(cells.shape[0]):
        for i in range(cells.shape[1]):
            if cells[b, i] < 0 or cells[b, i] >= n_cells[i]:
                return False
    return True


@_jit
def energies(v, cells, lower, upper, out):  # pragma: no cover - compiled
    """``out[b, s] = Σ_k g_k(cells[b, s]) v[b, k]`` for cells ``[B, S, D]``."""
    batch, n_starts, _ = cells.shape
    n_feat = lower.shape[0]
    active = np.empty((n_starts, n_feat), dtype=np.bool_)
    for b in range(batch):
        active_cells(cells[b], lower, upper, active)
        for s in range(n_starts):
            acc = 0.0
            for j in range(n_feat):
                if active[s, j]:
                    acc += v[b, j]
            out[b, s] = acc


@_jit
def _indicator(idx, size):  # pragma: no cover - compiled
    """Dense 0/1 float32 vector of length ``size`` with ones at ``idx`` (indices outside
    ``[0, size)`` are left out; callers check the range first)."""
    g = np.zeros(size, dtype=np.float32)
    for k in range(idx.shape[0]):
        if 0 <= idx[k] < size:
            g[idx[k]] = 1.0
    return g


@_jit
def all_finite(x):  # pragma: no cover - compiled
    """Whether every entry of the 2-D float array ``x`` is finite (no NaN, no inf)."""
    for b in range(x.shape[0]):
        for k in range(x.shape[1]):
            if not np.isfinite(x[b, k]):
                return False
    return True


@_jit
def in_range(idx, size):  # pragma: no cover - compiled
    """Whether every entry of the 2-D index array ``idx`` lies in ``[0, size)``."""
    for b in range(idx.shape[0]):
        for k in range(idx.shape[1]):
            if idx[b, k] < 0 or idx[b, k] >= size:
                return False
    return True


@_jit
def pair_sum(state_idx, action_idx, table, out):  # pragma: no cover - compiled
    """``out[b] = Σ_jk table[state_idx[b, j], action_idx[b, k]]``: ``F(s)ᵀ table G(a)``."""
    batch, n_s = state_idx.shape
    width = table.shape[1]
    acc = np.empty(width, dtype=np.float64)
    for b in range(batch):
        g = _indicator(action_idx[b], width)
        acc[:] = 0.0
        for j in range(n_s):
            row = table[state_idx[b, j]]
            for c in range(width):  # dense row times G(a): vectorises, unlike a gather
                acc[c] += row[c] * g[c]
        out[b] = acc.sum()


@_jit
def pair_add(state_idx, action_idx, coef, table):  # pragma: no cover - compiled
    """``table += Σ_b coef[b] F(s_b) G(a_b)ᵀ`` on the active pairs, in place."""
    batch, n_s = state_idx.shape
    width = table.shape[1]
    for b in range(batch):
        g = _indicator(action_idx[b], width) * table.dtype.type(coef[b])
        for j in range(n_s):
            row = table[state_idx[b, j]]
            for c in range(width):
                row[c] += g[c]


@_jit
def add_scaled(target, source, alpha):  # pragma: no cover - compiled
    """``target += alpha * source`` (both 2-D, same shape), in place."""
    rows, cols = target.shape
    for r in range(rows):
        for c in range(cols):
            target[r, c] += alpha * source[r, c]


@_jit
def energy_weights(state_idx, theta, n_a, norm, per_state, v, c0):  # pragma: no cover
    """Eq. 8 folded: ``u = F(s)ᵀθ``, ``v = (u[:n_a] - u[n_a:]) / norm``, ``c0 = Σ u[n_a:] /
    norm`` for state features ``[B, T_s]``; ``u`` summed in the order of ``state_idx``. With
    ``per_state``, ``u`` sums only the rows of the features below ``theta.shape[0] / 2`` (the
    rectangles containing the state) and each row's ``norm`` is ``n_a`` times their number (at
    least 1). False (nothing written for that row on) when an index is outside ``theta``."""
    batch, n_s = state_idx.shape
    u = np.empty(theta.shape[1], dtype=theta.dtype)
    half = theta.shape[0] // 2
    for b in range(batch):
        u[:] = 0.0
        inside = 0
        for j in range(n_s):
            row = state_idx[b, j]
            if row < 0 or row >= theta.shape[0]:
                return False
            if row < half:
                inside += 1
            elif per_state:  # a complement: not read
                continue
            for c in range(u.shape[0]):
                u[c] += theta[row, c]
        row_norm = norm
        if per_state:
            row_norm = float(n_a * max(inside, 1))
        acc = 0.0
        for k in range(n_a):
            v[b, k] = (u[k] - u[n_a + k]) / row_norm  # rounded once: as torch's float32 divide
            acc += u[n_a + k]
        c0[b] = acc / row_norm
    return True


@_jit
def uniform_cells(u, n_cells, out):  # pragma: no cover - compiled
    """Cells ``out [B, D]`` from uniforms ``u [B, D]`` in [0, 1) (float32 arithmetic)."""
    batch, dim = u.shape
    for b in range(batch):
        for i in range(dim):
            k = int(u[b, i] * np.float32(n_cells[i]))
            out[b, i] = min(k, n_cells[i] - 1)


@_jit
def cell_centres(cells, low, high, n_cells, out):  # pragma: no cover - compiled
    """Centres ``out [B, D]`` (float32) of grid cells ``cells [B, D]``."""
    batch, dim = cells.shape
    for i in range(dim):
        width = (high[i] - low[i]) / np.float32(n_cells[i])
        for b in range(batch):
            out[b, i] = low[i] + (np.float32(cells[b, i]) + np.float32(0.5)) * width


@_jit
def act(x, s_low, s_scale, s_cells, s_lower, s_upper, theta, norm, per_state, u_width,
        temperature, min_width, u_start, a_cells, a_lower, a_upper, inside_bits, sensitive_bits,
        noise, sweeps, a_low, a_high, out_cells, out_action, out_action_idx, out_state
        ):  # pragma: no cover - compiled
    """One Gibbs action per row of observations ``x [B, d_s]`` in one call: the state features
    (``grid_indices``) written to ``out_state [B, T_s]``, then :func:`act_coded`. False on a
    NaN or infinite observation."""
    if not grid_indices(x, s_low, s_scale, s_cells, s_lower, s_upper, out_state):
        return False
    return act_coded(out_state, theta, norm, per_state, u_width, temperature, min_width, u_start,
                     a_cells, a_lower, a_upper, inside_bits, sensitive_bits, noise, sweeps,
                     a_low, a_high, out_cells, out_action, out_action_idx)


@_jit
def act_coded(state_idx, theta, norm, per_state, u_width, temperature, min_width, u_start,
              a_cells, a_lower, a_upper, inside_bits, sensitive_bits, noise, sweeps, a_low,
              a_high, out_cells, out_action, out_action_idx):  # pragma: no cover - compiled
    """One Gibbs action per row of coded states ``state_idx [B, T_s]`` (in ``[0, 2T_s)``), each
    step the very kernel the step-by-step path calls: the folded Eq. 8 weights
    (``energy_weights``), the inverse temperature (1 for NGAC; with ``u_width [B·S, D]``
    uniforms, Q-learning's Eq. 10 ``1 / (T · max(width, min_width))`` over ``S`` uniform cells,
    ``spread``), the start cells from ``u_start`` (``uniform_cells``), the scans (``scan``) and
    the cells' centres (``cell_centres``) and their active features (``cell_indices``). Writes
    ``out_cells [B, D]``, ``out_action [B, D]`` and ``out_action_idx [B, T_a]``; False (nothing
    written) when a state feature lies outside ``theta``."""
    batch, dim = out_cells.shape
    n_a = a_lower.shape[0]
    real = theta.dtype.type
    v = np.empty((batch, n_a), dtype=theta.dtype)
    c0 = np.empty(batch, dtype=theta.dtype)
    if not energy_weights(state_idx, theta, n_a, norm, per_state, v, c0):
        return False
    scale = np.ones(batch, dtype=theta.dtype)
    if u_width.shape[0] > 0:
        width_cells = np.empty(u_width.shape, dtype=np.int64)
        uniform_cells(u_width, a_cells, width_cells)
        moments = np.empty((batch, 2), dtype=np.float64)
        spread(v, c0, width_cells.reshape((batch, u_width.shape[0] // batch, dim)), a_lower,
               a_upper, moments)
        floor = real(min_width)
        for b in range(batch):
            width = real(moments[b, 1])
            if width < floor:  # a NaN width stays NaN, as with torch's clamp_min
                width = floor
            scale[b] = real(1.0) / (real(temperature) * width)
    uniform_cells(u_start, a_cells, out_cells)
    scan(out_cells, v, scale, a_lower, a_upper, inside_bits, sensitive_bits, a_cells, noise,
         sweeps, False)  # uniform starts: on the grid
    cell_centres(out_cells, a_low, a_high, a_cells, out_action)
    cell_indices(out_cells, a_lower, a_upper, out_action_idx)
    return True


@_jit
def spread(v, c0, cells, lower, upper, out):  # pragma: no cover - compiled
    """Mean and standard deviation over ``cells [B, S, D]`` of ``c0 + Σ_k g_k v_k``:
    ``out [B, 2]`` (Eq. 10's offset and width)."""
    batch, n_starts, _ = cells.shape
    q = np.empty((batch, n_starts), dtype=np.float64)
    energies(v, cells, lower, upper, q)
    for b in range(batch):
        mean = 0.0
        for s in range(n_starts):
            q[b, s] += c0[b]
            mean += q[b, s]
        mean /= n_starts
        var = 0.0
        for s in range(n_starts):
            var += (q[b, s] - mean) ** 2
        out[b, 0] = mean
        out[b, 1] = np.sqrt(var / n_starts)


@_jit
def _values(critic, state_idx, next_idx):  # pragma: no cover - compiled
    """``V(s)`` and ``V(s')`` of Eq. 3: the means of the critic weights of the active
    features ``state_idx [T_s]`` and ``next_idx [T_s]``, summed in index order."""
    value = 0.0
    next_value = 0.0
    for j in range(state_idx.shape[0]):
        value += critic[state_idx[j]]
        next_value += critic[next_idx[j]]
    return value / state_idx.shape[0], next_value / state_idx.shape[0]


@_jit
def ngac_step(state_idx, action_idx, next_idx, reward, bootstrap, critic, w, theta, gamma,
              critic_rate, advantage_rate, alpha_p, diag):  # pragma: no cover - compiled
    """Fig. 3 steps 2-5 for a batch of ``B`` transitions, in place, mean-reduced.

    Every term is computed from the weights before the update. ``critic_rate`` is the step of
    an active critic weight per unit TD error, ``advantage_rate`` that of an active pair of
    ``w`` per unit ``δ - Â``. ``diag [B, 3]`` receives ``δ``, ``Â`` and ``V(s)``."""
    batch, n_s = state_idx.shape
    n_a = action_idx.shape[1]
    adv = np.empty(batch, dtype=np.float64)
    pair_sum(state_idx, action_idx, w, adv)
    for b in range(batch):
        value, next_value = _values(critic, state_idx[b], next_idx[b])
        diag[b, 0] = reward[b] + gamma * bootstrap[b] * next_value - value  # step 3: δ
        diag[b, 1] = adv[b] / (n_s * n_a)  # step 2: Â = ψᵀw
        diag[b, 2] = value
    pair_step = np.empty(batch, dtype=np.float64)
    for b in range(batch):
        critic_step = critic_rate * diag[b, 0] / batch
        for j in range(n_s):
            critic[state_idx[b, j]] += critic_step  # step 3: V(s) moves by α δ
        pair_step[b] = advantage_rate * (diag[b, 0] - diag[b, 1]) / batch
    pair_add(state_idx, action_idx, pair_step, w)  # step 4
    add_scaled(theta, w, alpha_p)  # step 5: θ ← θ + α_p w, with the updated w


@_jit
def ngac_trace_steps(state_idx, action_idx, next_idx, reward, bootstrap, ended, critic, w,
                     theta, z, big_z, gamma, decay, critic_rate, pair_rate, alpha_p, replacing,
                     diag):  # pragma: no cover - compiled
    """NGAC(λ) on each of ``B`` transitions in turn, in place: the traces ``z`` (critic) and
    ``big_z`` (the pairs of ``w``) decay by ``decay`` (γλ) and take the transition's active
    features (set to 1 when ``replacing``, else 1 added), the critic moves by ``critic_rate δ
    z``, ``w`` by ``pair_rate (δ Z - Â Ψ)``, ``θ`` by ``α_p w``; both traces restart at zero
    after a transition with ``bootstrap = 0`` or ``ended``. ``diag [B, 3]`` gets ``δ``, ``Â``
    and ``V(s)``. Returns the first row whose TD error is NaN or inf (not applied), else
    ``B``."""
    batch, n_s = state_idx.shape
    n_a = action_idx.shape[1]
    adv = np.empty(1, dtype=np.float64)
    for b in range(batch):
        value, next_value = _values(critic, state_idx[b], next_idx[b])
        delta = reward[b] + gamma * bootstrap[b] * next_value - value
        pair_sum(state_idx[b:b + 1], action_idx[b:b + 1], w, adv)
        advantage = adv[0] / (n_s * n_a)
        diag[b, 0] = delta
        diag[b, 1] = advantage
        diag[b, 2] = value
        if not np.isfinite(delta):
            return b
        for i in range(z.shape[0]):
            z[i] *= decay
        for i in range(big_z.shape[0]):
            for c in range(big_z.shape[1]):
                big_z[i, c] *= decay
        for j in range(n_s):
            row = state_idx[b, j]
            z[row] = 1.0 if replacing else z[row] + 1.0
            for k in range(n_a):
                col = action_idx[b, k]
                big_z[row, col] = 1.0 if replacing else big_z[row, col] + 1.0
        step = critic_rate * delta
        for i in range(z.shape[0]):
            critic[i] += step * z[i]
        pair_step = pair_rate * delta
        for i in range(w.shape[0]):
            for c in range(w.shape[1]):
                w[i, c] += pair_step * big_z[i, c]
        minus = pair_rate * advantage
        for j in range(n_s):
            for k in range(n_a):
                w[state_idx[b, j], action_idx[b, k]] -= minus
        add_scaled(theta, w, alpha_p)
        if bootstrap[b] == 0.0 or ended[b]:
            z[:] = 0.0
            big_z[:] = 0.0
    return batch


@_jit
def q_steps(state_idx, action_idx, next_idx, reward, bootstrap, starts, theta, n_a, norm, gamma,
            pair_rate, lower, upper, inside_bits, sensitive_bits, n_cells, max_sweeps,
            diag):  # pragma: no cover - compiled
    """Q-learning (Eq. 9) on each of ``B`` transitions in turn, in batch order, in place on
    ``theta``: ``Q(s, a)``, ``max_a' Q(s', a')`` by coordinate ascent from ``starts [B, S, D]``
    on the weights the rows before left, the target, and every active pair moved by
    ``pair_rate (y - Q)``. The arithmetic is ``theta``'s dtype where the loss's torch ops are
    (one row equals :meth:`QLearningLoss.update` on it). ``diag [B, 2]`` gets ``y - Q`` and
    ``Q``. Returns the first row whose TD error is NaN or inf (not applied), else ``B``; -1
    when a start lies off the grid."""
    batch, n_s = state_idx.shape
    dim = starts.shape[2]
    real = theta.dtype.type
    q64 = np.empty(1, dtype=np.float64)
    v = np.empty((1, n_a), dtype=theta.dtype)
    c0 = np.empty(1, dtype=theta.dtype)
    best_cells = np.empty((1, dim), dtype=starts.dtype)
    best = np.empty(1, dtype=np.float64)
    for b in range(batch):
        pair_sum(state_idx[b:b + 1], action_idx[b:b + 1], theta, q64)
        q = real(q64[0] / norm)
        energy_weights(next_idx[b:b + 1], theta, n_a, norm, False, v, c0)
        if not ascend(v, starts[b:b + 1], lower, upper, inside_bits, sensitive_bits, n_cells,
                      max_sweeps, best_cells, best):
            return -1
        next_value = c0[0] + real(best[0])
        target = reward[b] + real(gamma) * bootstrap[b] * next_value
        td = target - q
        diag[b, 0] = td
        if not np.isfinite(td):
            return b
        diag[b, 1] = q
        coef = np.empty(1, dtype=theta.dtype)
        coef[0] = real(pair_rate) * td
        pair_add(state_idx[b:b + 1], action_idx[b:b + 1], coef, theta)
    return batch


@_jit
def ngac_steps(state_idx, action_idx, next_idx, reward, bootstrap, critic, w, theta, gamma,
               critic_rate, advantage_rate, alpha_p, diag):  # pragma: no cover - compiled
    """:func:`ngac_step` on each of ``B`` transitions in turn, in batch order: transition ``b``
    sees the weights that transitions ``0 .. b-1`` updated (``B`` online learners sharing
    weights). One row is exactly :func:`ngac_step` on a batch of one."""
    for b in range(state_idx.shape[0]):
        ngac_step(state_idx[b:b + 1], action_idx[b:b + 1], next_idx[b:b + 1], reward[b:b + 1],
                  bootstrap[b:b + 1], critic, w, theta, gamma, critic_rate, advantage_rate,
                  alpha_p, diag[b:b + 1])


@_jit
def online_step(next_obs, act_obs, s_low, s_scale, s_cells, s_lower, s_upper, state_idx,
                action_idx, reward, terminated, critic, w, theta, starts, gamma, critic_rate,
                pair_rate, alpha_p, max_sweeps, next_idx, diag, act_state, norm, per_state,
                u_width, temperature, min_width, u_start, a_cells, a_lower, a_upper,
                inside_bits, sensitive_bits, noise, sweeps, a_low, a_high, out_cells,
                out_action, out_action_idx):  # pragma: no cover - compiled
    """One online step of ``B`` envs in one call.

    1. The next observations ``next_obs [B, d_s]`` coded (``grid_indices`` into ``next_idx``).
    2. The update on the ``B`` transitions in batch order (rewards rounded to float32,
       bootstrap ``1 - terminated``): Q-learning (:func:`q_steps`, ascent ``starts [B, S, D]``)
       where ``starts`` has rows, else NGAC (:func:`ngac_steps` on ``critic`` and ``w``, steps
       ``critic_rate``, ``pair_rate``, ``alpha_p``).
    3. Unless ``u_start`` has no rows, the next actions (:func:`act_coded`, from the given
       draws) on the coded next states, or, where an episode restarted (``act_obs`` has
       rows), on ``act_obs`` coded into ``act_state``.

    Returns 0; 1 on a NaN or infinite next observation (nothing done); 2 on one in
    ``act_obs`` (the update applied, no action); 3 when a TD error is not finite (the update
    applied as far as the learner's own call applies it, no action); 4 when a start lies off
    the grid (nothing done)."""
    if not grid_indices(next_obs, s_low, s_scale, s_cells, s_lower, s_upper, next_idx):
        return 1
    batch = state_idx.shape[0]
    if starts.shape[0] > 0:
        rewards, bootstrap = _rewards(reward, terminated, theta.dtype.type)
        done = q_steps(state_idx, action_idx, next_idx, rewards, bootstrap, starts, theta,
                       a_lower.shape[0], norm, gamma, pair_rate, a_lower, a_upper, inside_bits,
                       sensitive_bits, a_cells, max_sweeps, diag)
        if done < 0:
            return 4
        if done < batch:
            return 3
    else:
        rewards, bootstrap = _rewards(reward, terminated, np.float32)
        ngac_steps(state_idx, action_idx, next_idx, rewards, bootstrap, critic, w, theta,
                   gamma, critic_rate, pair_rate, alpha_p, diag)
        total = 0.0
        for b in range(batch):
            total += diag[b, 0]
        if not np.isfinite(total):
            return 3
    if u_start.shape[0] == 0:
        return 0
    if act_obs.shape[0] > 0:
        if not grid_indices(act_obs, s_low, s_scale, s_cells, s_lower, s_upper, act_state):
            return 2
    else:
        act_state[:] = next_idx
    act_coded(act_state, theta, norm, per_state, u_width, temperature, min_width, u_start,
              a_cells, a_lower, a_upper, inside_bits, sensitive_bits, noise, sweeps, a_low,
              a_high, out_cells, out_action, out_action_idx)  # the coding's indices: in theta
    return 0


@_jit
def _rewards(reward, terminated, real):  # pragma: no cover - compiled
    """The losses' reward and bootstrap of ``B`` transitions: each reward rounded to float32
    and ``1 - terminated`` in float32 (as ``LinearTDLoss.transition`` reads them), both then
    in ``real``."""
    batch = terminated.shape[0]
    rewards = np.empty(batch, dtype=real)
    bootstrap = np.empty(batch, dtype=real)
    for b in range(batch):
        rewards[b] = real(np.float32(reward[b]))
        bootstrap[b] = real(0.0) if terminated[b] else real(1.0)
    return rewards, bootstrap


@_jit
def ngac_lambda_steps(state_idx, action_idx, next_idx, reward, bootstrap, ended, expected,
                      same, v, w, theta, z, big_z, age, reward_stats, collision, beta,
                      average_reward, previous_value, updates, settings, horizon,
                      normalize_reward,
                      true_online, diag):  # pragma: no cover - compiled
    """``NGACLambdaLoss.update`` on each of ``B`` transitions in turn, in place.

    ``expected [B, T_a]`` holds ``E_π g`` (or ``g(a')``) and ``same [B]`` the collision sample
    of each row, both from the weights before the call. ``settings`` is ``[γ, γλ, α, α_p, κ,
    target (negative: none), log C, ρ_a, 1 / (T_a ρ_a), the true-online step, η, the
    target's annealing time constant (0: none), β's lower and upper bound, the target's floor
    (a fraction of log C)]``; ``updates``
    counts the transitions learned.
    The traces are kept on the rows of ``age >= 0`` only (``age``: steps since the row's
    rectangle last held the state; -1 off the trace), and a row leaves them once its age passes
    ``horizon``.
    The scalars (``collision``, ``beta``, ...) are 0-d float64 arrays. ``diag [B, 3]``
    gets ``δ``, ``Â`` and ``V(s)``. Returns the first row whose TD error is NaN or inf (not
    applied), else ``B``."""
    batch, n_feat = state_idx.shape
    n_s, n_a = w.shape
    gamma, decay, alpha, alpha_p = settings[0], settings[1], settings[2], settings[3]
    kappa, target, log_cells, rho = settings[4], settings[5], settings[6], settings[7]
    g_scale, online_step, eta, anneal = settings[8], settings[9], settings[10], settings[11]
    beta_low, beta_high, floor = settings[12], settings[13], settings[14]
    real = w.dtype.type
    psi = np.empty(n_a, dtype=w.dtype)
    acc = np.empty(n_a, dtype=np.float64)
    rows = np.empty(n_feat, dtype=np.int64)
    live = np.empty(n_s, dtype=np.int64)
    for b in range(batch):
        n_in = 0
        value = 0.0
        for j in range(n_feat):  # A(s): the rectangles containing s
            if state_idx[b, j] < n_s:
                rows[n_in] = state_idx[b, j]
                value += v[state_idx[b, j]]
                n_in += 1
        value = value / n_in if n_in else 0.0
        next_value = 0.0
        n_next = 0
        for j in range(n_feat):
            if next_idx[b, j] < n_s:
                next_value += v[next_idx[b, j]]
                n_next += 1
        next_value = next_value / n_next if n_next else 0.0
        r = float(reward[b])
        if normalize_reward:  # Welford's running mean and squared deviations
            count = reward_stats[0] + 1.0
            dev = r - reward_stats[1]
            reward_stats[1] += dev / count
            reward_stats[2] += dev * (r - reward_stats[1])
            reward_stats[0] = count
            std = np.sqrt(reward_stats[2] / count) if count > 1.0 else 1.0
            r = r / max(std, 1e-8)
        delta = r - average_reward[()] + gamma * bootstrap[b] * next_value - value
        diag[b, 0] = delta
        diag[b, 2] = value
        if not np.isfinite(delta):
            diag[b, 1] = 0.0
            return b
        average_reward[()] += eta * delta  # differential: R̄ follows the TD error
        for k in range(n_a):
            psi[k] = -expected[b, k]
        for k in range(action_idx.shape[1]):
            if action_idx[b, k] < n_a:
                psi[action_idx[b, k]] += real(g_scale)
        acc[:] = 0.0
        for j in range(n_in):
            row = w[rows[j]]
            for k in range(n_a):
                acc[k] += row[k]
        adv = 0.0
        for k in range(n_a):
            adv += acc[k] * psi[k]
        adv = adv / n_in if n_in else 0.0
        diag[b, 1] = adv
        if decay > 0.0:
            dutch = 0.0  # zᵀx before the decay (true online)
            if true_online:
                for j in range(n_in):
                    dutch += z[rows[j]]
                dutch = dutch / n_in if n_in else 0.0
            n_live = 0
            for i in range(n_s):  # age the trace's rows; drop those past the horizon
                if age[i] < 0:
                    continue
                age[i] += 1
                if age[i] > horizon:
                    age[i] = -1
                    z[i] = 0.0
                    big_z[i, :] = 0.0
                    continue
                z[i] *= real(decay)
                for k in range(n_a):
                    big_z[i, k] *= real(decay)
            for j in range(n_in):
                age[rows[j]] = 0
                if true_online:  # dutch: z += (1 - a γλ zᵀx) x, x = 1_A(s) / n(s)
                    z[rows[j]] += real((1.0 - online_step * decay * dutch) / n_in)
                else:
                    z[rows[j]] = 1.0  # replacing: binary features
                for k in range(n_a):
                    big_z[rows[j], k] += psi[k]  # accumulating: ψ is signed
            for i in range(n_s):
                if age[i] >= 0:
                    live[n_live] = i
                    n_live += 1
            if true_online:
                step = online_step * (delta + value - previous_value[()])
                for i in range(n_live):
                    v[live[i]] += real(step * z[live[i]])
                fix = real(online_step * (value - previous_value[()]) / n_in) if n_in else 0.0
                for j in range(n_in):
                    v[rows[j]] -= fix
                previous_value[()] = next_value * bootstrap[b]
            else:
                step = alpha * delta
                for i in range(n_live):
                    v[live[i]] += real(step * z[live[i]])
            pair = real(alpha * delta)
            for i in range(n_live):
                row = w[live[i]]
                trace = big_z[live[i]]
                for k in range(n_a):
                    row[k] += pair * trace[k]
            minus = real(alpha * adv)
            for j in range(n_in):
                row = w[rows[j]]
                for k in range(n_a):
                    row[k] -= minus * psi[k]
            if bootstrap[b] == 0.0 or ended[b]:
                for i in range(n_live):
                    z[live[i]] = 0.0
                    big_z[live[i], :] = 0.0
                    age[live[i]] = -1
                previous_value[()] = 0.0
        else:
            step = real(alpha * delta)
            pair = real(alpha * (delta - adv))
            for j in range(n_in):
                v[rows[j]] += step
                row = w[rows[j]]
                for k in range(n_a):
                    row[k] += pair * psi[k]
        updates[()] += 1
        beta_old = beta[()]
        if target >= 0.0:  # the collision average and β's multiplicative step
            collision[()] += kappa * (same[b] - collision[()])
            entropy = -np.log(max(collision[()], 1e-12)) / log_cells
            goal = target
            if anneal > 0.0:  # from 1 (uniform) down to the target
                goal = target + (1.0 - target) * np.exp(-updates[()] / anneal)
            goal = max(goal, floor)
            beta[()] = min(max(beta_old * np.exp(kappa * (entropy - goal)), beta_low),
                           beta_high)
        # θ = β θ_nat / ρ_a: rescaled to the new β, then the step θ_nat += α_p w
        ratio = real(beta[()] / beta_old)
        coef = real(beta[()] * alpha_p / rho)
        for i in range(n_s):
            row = theta[i]
            wi = w[i]
            if ratio != 1.0:
                for k in range(n_a):
                    row[k] = row[k] * ratio + coef * wi[k]
            else:
                for k in range(n_a):
                    row[k] += coef * wi[k]
    return batch


@_jit
def ngac_lambda_online(next_obs, s_low, s_scale, s_cells, s_lower, s_upper, state_idx,
                       action_idx, cells, reward, terminated, ended, expected, same,
                       draw_second, theta, norm, per_state, u_start_a, noise_a, u_start_n,
                       noise_n,
                       n_cells, a_lower, a_upper, inside_bits, sensitive_bits, sweeps, a_low,
                       a_high, v, w, z, big_z, age, reward_stats, collision, beta,
                       average_reward, previous_value, updates, settings, horizon,
                       normalize_reward, true_online, u_pick, epsilon, u_unif, repeat_k, seen,
                       last_seen, has_last, next_idx, diag, second, second_action,
                       second_idx, raw_cells, out_cells, out_action, out_action_idx,
                       run):  # pragma: no cover - compiled
    """One online step of ``NGACLambdaLoss`` on ``B`` transitions in one call, with the draws
    made before it: ``s'`` coded into ``next_idx`` (``grid_indices``); the rewards and
    bootstraps read as the losses read them (``_rewards``); with ``draw_second``, the
    update's draw ``a'`` of each state from ``θ`` before the update (``act_coded`` on
    ``u_start_a``, ``noise_a``) and from it ``expected`` (``g(a')``, ``settings[8]`` on its
    rectangles) and ``same`` (whether ``a'`` is the action taken), else both as given; the
    update (``ngac_lambda_steps``); the next actions from the coded next states (``act_coded``
    on ``u_start_n``, ``noise_n``; the sample's cells in ``raw_cells``), then each row's cells
    replaced by the uniform cells of ``u_unif`` where ``u_pick < epsilon`` (float32) or, with
    ``repeat_k > 0``, where ``seen`` repeats ``last_seen`` (``has_last``) for the ``repeat_k``-th
    time in a row (``run``, the new run lengths), with their centres and features. Returns the
    first row whose TD error is not finite (``B`` when none), or -1 (nothing done) when an
    observation is NaN or inf."""
    batch = state_idx.shape[0]
    if not grid_indices(next_obs, s_low, s_scale, s_cells, s_lower, s_upper, next_idx):
        return -1
    no_width = np.empty((0, cells.shape[1]), dtype=np.float32)
    n_a = w.shape[1]
    if draw_second:  # the policy's own sample, never mixed: E_π g and the collision drawn
        act_coded(state_idx, theta, norm, per_state, no_width, 1.0, 0.0, u_start_a, n_cells,
                  a_lower, a_upper, inside_bits, sensitive_bits, noise_a, sweeps, a_low, a_high,
                  second, second_action, second_idx)
        g = np.float32(settings[8])
        for b in range(batch):
            expected[b, :] = 0.0
            for k in range(second_idx.shape[1]):
                if second_idx[b, k] < n_a:
                    expected[b, second_idx[b, k]] = g
            same[b] = 1.0
            for i in range(cells.shape[1]):
                if cells[b, i] != second[b, i]:
                    same[b] = 0.0
    rewards, bootstrap = _rewards(reward, terminated, np.float32)
    done = ngac_lambda_steps(state_idx, action_idx, next_idx, rewards, bootstrap, ended,
                             expected, same, v, w, theta, z, big_z, age, reward_stats,
                             collision, beta, average_reward, previous_value, updates, settings,
                             horizon, normalize_reward, true_online, diag)
    if done < batch:
        return done
    act_coded(next_idx, theta, norm, per_state, no_width, 1.0, 0.0, u_start_n, n_cells,
              a_lower, a_upper, inside_bits, sensitive_bits, noise_n, sweeps, a_low, a_high,
              raw_cells, out_action, out_action_idx)
    out_cells[:] = raw_cells
    if u_pick.shape[0] == 0:  # no uniform actions
        return batch
    pick = np.empty(batch, dtype=np.bool_)
    for b in range(batch):
        pick[b] = u_pick[b] < np.float32(epsilon)
        if repeat_k > 0:
            repeated = has_last
            if has_last:
                for i in range(seen.shape[1]):
                    if last_seen[b, i] != seen[b, i]:
                        repeated = False
                        break
            run[b] = run[b] + 1 if repeated else 0
            if run[b] >= repeat_k:
                pick[b] = True
    if pick.any():
        uniform = np.empty(out_cells.shape, dtype=np.int64)
        uniform_cells(u_unif, n_cells, uniform)
        centres = np.empty(out_action.shape, dtype=out_action.dtype)
        cell_centres(uniform, a_low, a_high, n_cells, centres)
        idx = np.empty(out_action_idx.shape, dtype=np.int64)
        cell_indices(uniform, a_lower, a_upper, idx)
        for b in range(batch):
            if pick[b]:
                out_cells[b, :] = uniform[b]
                out_action[b, :] = centres[b]
                out_action_idx[b, :] = idx[b]
    return batch
