// The project's config file: one JSON object with a section per module.
#pragma once

#include <string>

#include "envs/config.h"

namespace higher {

struct ProjectConfig {
  EnvConfig env;  // section "env"
};

// Defaults when path is empty; otherwise the file, whose unknown sections and keys are errors.
ProjectConfig LoadProjectConfig(const std::string& path);

}  // namespace higher
