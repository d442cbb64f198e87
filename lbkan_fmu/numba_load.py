"""Loading a kernel from numba's disk cache with only the work a load needs.

A warm ``lbkan-fmu run`` of the paper scenario compiles nothing: it loads one function, the fused
loop, from the cache.  numba does two things at every load that only a *compile* needs, 0.1 s of a
0.5-s command (``benchmarks/bench_startup.py``, 2026-12-24):

1. **numba's compiler set-up** (``Cache.load_overload`` calls ``target_context.refresh()``): it
   imports numba's lowering modules (arrays, random, datetime, typed containers, …, ~35 ms),
   installs their registries and refreshes the typing context (every ``@overload``, ~20 ms), and
   initialises its memory runtime (NRT, ~15 ms, which a loaded function does need).  Here a load
   initialises the runtime only; the first compile of the process sets the rest up, as before,
   since numba's compiler refreshes both contexts when it starts (``CompilerBase.__init__``).
   Loaded machine code needs the symbols the process hands LLVM: numba's C helpers and the C
   math functions (set up with the target, before any load), the runtime's (here), and the
   hash secret (``numba.cpython.hashing``, which ``import numba`` imports); the other lowering
   modules add none at their import.  (A load still imports a module its code's environment names,
   as numba does: the fused loop's names ``numba.np.arraymath``.)
2. **The linking IR**: numba caches a function as its machine code *and* the optimised LLVM IR of
   its library (every kernel it calls linked in), kept so that a later compile can link the
   function into its own code, and a load parses that IR (``ll.parse_bitcode``: the fused loop's
   is 734 kB, 35 ms) and takes the names it defines.  Here libraries are
   :class:`LazyLinkLibrary`, which saves those names beside the entry, registers them at a load
   (the JIT engine checks them before handing out a function's address) and parses the IR when a
   compile first links the library into its own (``_get_module_for_linking``).

The machine code loaded is numba's, so a loaded kernel's numbers are untouched (the suite's
results, and ``tests/test_numba_load.py``, which also checks that a load parses and imports
nothing more and that a compile after it links the loaded kernel).  An entry saved by numba's own
class (two items) loads numba's way; a numba without these hooks is left alone (:func:`install`).
"""

from __future__ import annotations


def install() -> bool:
    """Set up numba's loads as described above; ``False`` if this numba lacks the hooks (nothing changed)."""
    try:
        import llvmlite.binding as ll
        from numba.core import caching, codegen
        from numba.core.runtime import rtsys
        base = codegen.JITCodeLibrary
        current = codegen.JITCPUCodegen._library_class
        base._unserialize, base._get_module_for_linking, base.serialize_using_object_code   # noqa: B018
        caching.Cache._load_overload, caching.Cache._guard_against_spurious_io_errors        # noqa: B018
        rtsys.initialize                # noqa: B018
    except (ImportError, AttributeError):
        return False
    if current is not base:             # installed already, or another library's own class
        return current.__name__ == "LazyLinkLibrary"

    class LazyLinkLibrary(base):
        """numba's JIT library, its linking IR parsed when first linked (item 2)."""

        _bitcode = None

        def serialize_using_object_code(self):
            name, kind, (object_code, bitcode) = super().serialize_using_object_code()
            mod = self._get_module_for_linking()
            names = tuple(gv.name for group in (mod.functions, mod.global_variables) for gv in group
                          if not gv.is_declaration)
            return name, kind, (object_code, bitcode, names)

        @classmethod
        def _unserialize(cls, codegen_, state):
            name, kind, data = state
            if kind != "object" or len(data) != 3:
                return super()._unserialize(codegen_, state)
            object_code, bitcode, names = data
            self = codegen_.create_library(name)
            self.enable_object_caching()
            self._set_compiled_object(object_code)
            self._bitcode = bitcode
            self._finalize_final_module()
            self._codegen._engine._defined_symbols.update(names)
            return self

        def _get_module_for_linking(self):
            if self._bitcode is not None:
                self._shared_module = ll.parse_bitcode(self._bitcode)
                self._bitcode = None
            return super()._get_module_for_linking()

    def load_overload(self, sig, target_context):
        """numba's ``Cache.load_overload`` with the runtime set up instead of the whole compiler (item 1)."""
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)

    codegen.JITCPUCodegen._library_class = LazyLinkLibrary
    caching.Cache.load_overload = load_overload
    return True
