"""`upfc-cosim cache [info|clear]`: where the unzip cache lives, what it holds, and emptying it.

See :mod:`cosim.master.cache` (location ``$UPFC_COSIM_CACHE``, else ``$XDG_CACHE_HOME/upfc-cosim``, else
``~/.cache/upfc-cosim``; bound ``$UPFC_COSIM_CACHE_MAX_ENTRIES`` / ``$UPFC_COSIM_CACHE_MAX_MB``). ``clear`` keeps
only the entries a running process is using, and says how many.
"""
from __future__ import annotations


def add_arguments(parser) -> None:
    parser.add_argument("action", nargs="?", choices=("info", "clear"), default="info",
                        help="info: location, entries and size (default); clear: remove every entry not in use")


def run(args) -> int:
    from cosim.master import cache

    bound = cache.check_environment()
    where = cache.root()
    if args.action == "clear":
        removed, kept = cache.clear()
        print(f"{where}: removed {len(removed)} entries" + (f", kept {len(kept)} in use by running processes"
                                                             if kept else ""))
        return 0
    present = cache.entries()
    print(f"{where}: {len(present)} entries, {sum(e.bytes for e in present) / 1e6:.1f} MB "
          f"(bound {bound.max_entries} entries, {bound.max_bytes / 1e6:.0f} MB)")
    return 0
