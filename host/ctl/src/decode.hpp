// Frames in the protocol's terms, read through its table (can_protocol.hpp): a message's name and
// signals with the names of enumerated values, as one text line and as JSON; an Error's reason
// with what its detail means.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "ldm/can_protocol.hpp"

namespace ldm::ctl {

// "node 1 Heartbeat state=moving fault=none move_done=0 seq=17"; an id whose command the table
// does not know as candump shows it ("3FF   [2]  01 02").
std::string describe(const can::CanFrame& f);
// The same as JSON: id, node, message, remote, and the signals by name (enumerated ones by
// value name); an unknown id with its raw data.
nlohmann::json describe_json(const can::CanFrame& f);

// "faulted (the node is in its fault state: clear it first, ldmctl clear)".
std::string reason_text(const can::Error& e);
const char* reason_name(can::Reason r);
const char* state_name(can::NodeState s);
const char* fault_name(can::FaultCode f);
// "Move", or "command 0x1F" for a number the table does not know.
std::string command_name(std::uint8_t cmd);

}  // namespace ldm::ctl
