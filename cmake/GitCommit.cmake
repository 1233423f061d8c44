# The git commit the build was configured from, for `fleetmap --version`.
# Read at configure time; CMake re-runs when HEAD or its branch moves, so a
# new commit reaches the binary on the next build. Outside a git checkout (a
# source tarball) or without git the commit is "unknown".
#
# Also a script: cmake -DFLEETMAP_GIT_DIR=DIR -P cmake/GitCommit.cmake prints
# DIR's commit (tests/tools checks the fallback with it).

# fleetmap_git_commit(<out-var> <dir>): HEAD's abbreviated hash, or "unknown".
function(fleetmap_git_commit out dir)
  set(commit unknown)
  find_program(FLEETMAP_GIT_EXECUTABLE git)
  if(FLEETMAP_GIT_EXECUTABLE)
    execute_process(COMMAND ${FLEETMAP_GIT_EXECUTABLE} -C ${dir} rev-parse --short=12 HEAD
                    RESULT_VARIABLE rc OUTPUT_VARIABLE head ERROR_QUIET OUTPUT_STRIP_TRAILING_WHITESPACE)
    if(rc EQUAL 0 AND head MATCHES "^[0-9a-f]+$")
      set(commit ${head})
    endif()
  endif()
  set(${out} ${commit} PARENT_SCOPE)
endfunction()

# fleetmap_reconfigure_on_new_commit(<dir>): re-run CMake when HEAD (a branch
# switch) or the branch it points at (a commit) changes. Works in worktrees,
# whose HEAD lives in their own git dir and whose branches in the common one.
function(fleetmap_reconfigure_on_new_commit dir)
  if(NOT FLEETMAP_GIT_EXECUTABLE)
    return()
  endif()
  execute_process(COMMAND ${FLEETMAP_GIT_EXECUTABLE} -C ${dir} rev-parse --absolute-git-dir --git-common-dir
                          --symbolic-full-name HEAD
                  RESULT_VARIABLE rc OUTPUT_VARIABLE lines ERROR_QUIET OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(NOT rc EQUAL 0)
    return()
  endif()
  string(REPLACE "\n" ";" lines "${lines}")
  list(LENGTH lines count)
  list(GET lines 0 git_dir)
  list(GET lines 1 common_dir)
  get_filename_component(common_dir "${common_dir}" ABSOLUTE BASE_DIR "${dir}")
  set(watched "${git_dir}/HEAD")
  if(count GREATER 2)
    list(GET lines 2 ref)
    if(EXISTS "${common_dir}/${ref}")
      list(APPEND watched "${common_dir}/${ref}")
    elseif(EXISTS "${common_dir}/packed-refs")
      list(APPEND watched "${common_dir}/packed-refs")
    endif()
  endif()
  set_property(DIRECTORY "${PROJECT_SOURCE_DIR}" APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${watched})
endfunction()

if(CMAKE_SCRIPT_MODE_FILE AND DEFINED FLEETMAP_GIT_DIR)
  fleetmap_git_commit(commit "${FLEETMAP_GIT_DIR}")
  message("${commit}")
endif()
