"""The ceilings every reader and command holds to: one table, so a file refused by one reader is
refused by all, and the README can list them, with their reasons, in one table.

Each is far above what real material needs and low enough that no input makes the work or the
memory it asks for run away; each is checked while a file is parsed, before the work that grows
with it, and refused in one line naming the limit."""

MAX_JOINTS = 10_000          # joints of a skeleton, nodes of a glTF (real rigs: a few hundred)
MAX_DEPTH = 1_000            # joints from a root to its deepest leaf (real chains: a few dozen)
MAX_POSES = 10_000_000       # frames (or keys, or ticks) × joints held at once: 10M × 56 B ≈ 0.5 GB
MAX_DISTANCE = 1e7           # |offset|, |translation| in a file's own units (10,000 km in metres)
MAX_SCALE = 1e6              # |scale| of a node, and at least 1 / MAX_SCALE
MAX_ANIMATION_SECONDS = 86_400.0   # a key time of an animation or a recording (one day)
MAX_ITEMS = 100_000          # entries of any one list in a file (glTF accessors, script commands)
MAX_WORD = 1_000             # characters of one word of a text format (a name, a number)
MAX_VERTICES = 4_000_000     # vertices of a character's skin (the squid: 24k; a film character: ~1M)
MAX_EDITS = 10_000           # operations an edit log holds (each keeps what undo needs)
MAX_UNDO_BYTES = 1 << 30     # arrays the undo history keeps; older steps are then undone by replay
MAX_EDITS_PER_RUN = 1_000    # operations one ops file or session script may apply
MAX_EXPORT_KEYS = 1_000_000  # keys per joint of an exported animation (9 hours at 30 fps)
