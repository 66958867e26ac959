// Rebuild the Python plant's Pinocchio model from pinocchio.Model.saveToString(): the exact model
// (joints, inertias, armature, gravity, frames) whatever was changed after loading the URDF.
// Kept alone in this file: Pinocchio's serialization headers are the heaviest to compile.
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>

#include <stdexcept>
#include <string>

namespace atrias_core
{
  void load_model(pinocchio::Model & model, const std::string & text)
  {
    try
    {
      model.loadFromString(text);
    }
    catch (const std::exception & e)
    {
      throw std::runtime_error(
        std::string("could not read the Pinocchio model (pinocchio.Model.saveToString): ")
        + e.what());
    }
  }
} // namespace atrias_core
