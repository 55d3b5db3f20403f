"""proute test suite (a package, so ``tests.scenes`` wins over any installed ``tests``)."""
