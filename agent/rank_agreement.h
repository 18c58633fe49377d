// Where a run starts, for every rank of a group: what each was started with must agree with rank
// 0's, and rank 0 hands each its state from the checkpoint.
#pragma once

#include <map>
#include <string>

#include "agent/train.h"

namespace higher {

// Rank 0 (or the only process) checks the run directory and reads the checkpoint on --resume. In
// a group, each other rank first sends rank 0 what it was started with; rank 0 answers each with
// its state from the checkpoint (with the shared tokenizer and networks), nothing for a fresh run,
// or the error that stops them all.
std::map<std::string, std::string> JoinRun(const TrainOptions& options, const std::string& checkpoint_path);

}  // namespace higher
