# End-to-end and golden tests that span modules live here; unit tests sit beside their code.
add_subdirectory(parity)
add_subdirectory(e2e)
