"""An independent implementation of the package's math, dense and obvious, for the tests only.

The package writes each law once, as compiled row functions; these numpy forms (dense matrices and
pseudoinverses, loops over robots where that is clearer) check them to a tolerance.
"""
