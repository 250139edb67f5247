"""What the tests share: fixtures' building blocks, scripted clients, fakes and test studies.

Tests import from here, never from another test module or a conftest; the benchmarks and the
screenshot script may import from here too.
"""
