file(GLOB app_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(dama ${app_sources})
target_link_libraries(dama PRIVATE dama_core CLI11::CLI11)
target_precompile_headers(dama REUSE_FROM dama_pch)
