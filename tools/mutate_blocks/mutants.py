# ruff: noqa: E501
# (a table of source snippets, each on one line as it stands in the source)
"""(module, old, new, note): one textual change each, applied to the module's source:
the hand pass by blocks (hand_motion's rows, _pass, _blocked_pass, _hand_pass's offset)."""
H, S = "hapticlab.engine.articulated_hand", "hapticlab.engine.articulated_setup"
MUTANTS = [
    # hand_motion
    (H, "        return 2 if getattr(entry, \"grid_row\", None) is not None else 1", "        return 1", "every signal written on the grid (the path before)"),
    (H, "    step = period / substeps\n    if hand is None:", "    step = period / substeps * (1.0 + 1e-15)\n    if hand is None:", "the rows' step off by 1e-15"),
    (H, "                force[a, 0] = 0.0  # never read: the pass evaluates the row", "                force[a, 0] = math.nan", "EQUIVALENT? an evaluated force's column 0 never read"),
    (H, "            signals[_M_ANCHOR, a, :len(row)] = signals[_M_RATE, a, :len(row)] = row", "            signals[_M_ANCHOR, a, :len(row)] = row", "EQUIVALENT? the rate's row (the pass reads the anchor's)"),
    (H, "                signals[_M_FORCE, a, :len(row)] = row", "                signals[_M_FORCE, a, 1:len(row)] = row[1:]", "force's row loses its kind code"),
    (H, "    for array in (*motion[:4], motion.signals):", "    for array in motion[:4]:", "rows left writable"),
    # _pass
    (H, "    if motion.count > 1 and np.any(motion.stride == 2):", "    if motion.count > 1 and np.all(motion.stride == 2):", "blocks only where every row is a signal"),
    (H, "    if motion.count > 1 and np.any(motion.stride == 2):", "    if np.any(motion.stride == 2):", "EQUIVALENT? a held hand has no stride 2"),
    # _blocked_pass
    (H, "    local = np.minimum(stride, 1)", "    local = stride", "block strides 2 read as grid strides"),
    (H, "                _grid(signals[_M_FORCE, a], 1.0, 0.0, False, step, start, f_blk[a], no_rate)", "                _grid(signals[_M_FORCE, a], 1.0, 0.0, False, step, 0, f_blk[a], no_rate)", "force's block evaluated from 0"),
    (H, "                _grid(signals[_M_ANCHOR, a], 1.0, 0.0, False, step, start, x_blk[a], r_blk[a])", "                _grid(signals[_M_ANCHOR, a], 1.0, 0.0, False, step, start + 1, x_blk[a], r_blk[a])", "anchor's block one point late"),
    (H, "        if count - start < width:", "        if False:", "last block as wide as the others"),
    (H, "                f_blk[a, 0] = force[a, 0]", "                f_blk[a, 0] = 0.0", "held force dropped in a block"),
    (H, "                r_blk[a, 0] = rate[a, 0]", "                r_blk[a, 0] = anchor[a, 0]", "held rate is the anchor in a block"),
    (H, "                r_blk[a, :] = rate[a, start:start + width]", "                r_blk[a, :] = anchor[a, start:start + width]", "copied rate is the anchor"),
    (H, "                f_blk[a, :] = force[a, start:start + width]", "                f_blk[a, :] = force[a, 0:width]", "copied force from the grid's start"),
    (H, "        bad_f = bad_f or code == _M_FORCE", "        bad_f = code == _M_FORCE", "force's refusal: the last block only"),
    (H, "        bad_x = bad_x or code == _M_ANCHOR", "        bad_x = code == _M_ANCHOR", "anchor's refusal: the last block only"),
    (H, "    return _M_FORCE if bad_f else (_M_ANCHOR if bad_x else -1)", "    return _M_ANCHOR if bad_x else (_M_FORCE if bad_f else -1)", "blocks: precedence swapped"),
    # _hand_pass's offset
    (H, "            total = tau[j, first + start:first + stop]", "            total = tau[j, start:stop]", "torque written at the block's own columns"),
    (H, "                    ticks[tick0 + tick, _M_ANCHOR, a] = anchor[a, s_x * tick]", "                    ticks[tick, _M_ANCHOR, a] = anchor[a, s_x * tick]", "anchor's ticks at the block's own rows"),
    (H, "            hi = min(rows - tick0, (stop + substeps - 1) // substeps)", "            hi = min(rows - tick0 - 1, (stop + substeps - 1) // substeps)", "a block's last tick dropped"),
    (H, "    if rows == 1 and first == 0:", "    if rows == 1:", "EQUIVALENT? one row: one block"),
    (H, "    tick0 = first // substeps", "    tick0 = first // substeps + 1", "ticks one row late"),
]
