// A ModelSpec from the dict that kinova_safe_compliance.dynamics.model_arrays() returns.
//
// Each compiled core takes the model as plain arrays, so no pybind11 type is shared between
// the extension modules.
#pragma once

#include "gen3_model.hpp"

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace ksc {

inline ModelSpec model_spec_from_dict(const pybind11::dict& d) {
  namespace py = pybind11;
  ModelSpec spec;
  spec.joint_placements = d["joint_placements"].cast<std::vector<Eigen::Matrix4d>>();
  spec.masses = d["masses"].cast<std::vector<double>>();
  spec.coms = d["coms"].cast<std::vector<Eigen::Vector3d>>();
  spec.inertias = d["inertias"].cast<std::vector<Eigen::Matrix3d>>();
  auto names = d["frame_names"].cast<std::vector<std::string>>();
  auto parents = d["frame_parents"].cast<std::vector<int>>();
  auto placements = d["frame_placements"].cast<std::vector<Eigen::Matrix4d>>();
  if (spec.joint_placements.size() != NV || spec.masses.size() != NV || spec.coms.size() != NV ||
      spec.inertias.size() != NV || names.size() != parents.size() || names.size() != placements.size()) {
    throw py::value_error("model arrays: 7 joints and one parent and placement per frame expected");
  }
  for (size_t i = 0; i < names.size(); ++i) spec.frames.push_back({names[i], parents[i], placements[i]});
  return spec;
}

}  // namespace ksc
