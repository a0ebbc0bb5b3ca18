"""Foundation layer (imported by every other): typed ``params.yaml`` sections
(:mod:`~hatraj.core.config`), atomic I/O, progress lines, numpy/torch array helpers and the
package import closure behind ``dvc.yaml``'s code deps."""
