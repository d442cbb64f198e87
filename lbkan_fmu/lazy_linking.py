"""Loading a kernel from numba's cache without parsing the LLVM IR that only linking needs.

numba caches a compiled function as its machine code *and* the optimised LLVM IR of its library
(every kernel it calls linked in), the IR kept so that a later compile can link the function into
its own code.  A load parses that IR, always (``CPUCodeLibrary._unserialize``: ``ll.parse_bitcode``)
and takes the names it defines.  For a loop called from Python nothing ever links it: ``lbkan-fmu
run`` of the paper scenario loads one, the fused loop, whose IR is 734 kB, and parsing it was 35 of
the 40 ms of loading compiled code (``benchmarks/bench_startup.py``).

:func:`install` has numba create its libraries as :class:`LazyLinkLibrary`, which differs in two
places:

1. saving to the cache, it stores beside the machine code and the IR the names the IR defines
   (what numba takes from the parsed IR at a load: the JIT engine's list of defined symbols, which
   it checks before handing out a function's address);
2. loading, it registers those names and keeps the IR as bytes, parsed when a compile first links
   the library into its own (``_get_module_for_linking``).

The machine code is loaded as before (the object file, through numba's object cache), so the
numbers a loaded kernel gives are untouched.  ``tests/test_lazy_linking.py`` compiles a kernel
that calls one loaded from the cache, and checks that a plain load parses nothing.  An entry saved
by numba's own class (two items) loads numba's way; another numba without these hooks is left alone.
"""

from __future__ import annotations



def install() -> bool:
    """Make numba's JIT libraries lazy about their linking IR; ``False`` if this numba has no such hooks."""
    try:
        import llvmlite.binding as ll
        from numba.core import codegen
        base = codegen.JITCodeLibrary
        current = codegen.JITCPUCodegen._library_class
        base._unserialize, base._get_module_for_linking, base.serialize_using_object_code   # noqa: B018
    except (ImportError, AttributeError):
        return False
    if current is not base:             # installed already, or another library's own class
        return current.__name__ == "LazyLinkLibrary"

    class LazyLinkLibrary(base):
        """numba's JIT library, its linking IR parsed when first linked (module docstring)."""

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

    codegen.JITCPUCodegen._library_class = LazyLinkLibrary
    return True
