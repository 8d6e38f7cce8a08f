# A program outside the rigless tree that uses the installed client library, the way a
# content pipeline would. CI installs rigless to a prefix and builds this against it:
#   cmake -S examples/client_consumer -B build/consumer -DCMAKE_PREFIX_PATH=<prefix>
cmake_minimum_required(VERSION 3.25)
project(rigless_client_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
# The client needs neither assimp nor OpenMesh; the io component (file loading) would.
find_package(rigless 0.1 CONFIG REQUIRED OPTIONAL_COMPONENTS io)
message(STATUS "rigless::io found: ${rigless_io_FOUND}")
add_executable(rigless_client_example main.cc)
target_link_libraries(rigless_client_example PRIVATE rigless::client)
