// Translation unit that owns the precompiled libtorch header (see CMakeLists.txt).
