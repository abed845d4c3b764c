// A minimal Cortex-M4F image around the runtime, for its flash and RAM size (arm-none-eabi-size):
// the control loop of a drive, reading a sensor and writing an actuator through volatile
// "registers", with static storage for G1's 2 s windows at 1 kHz and the shipped policy in flash.
#include "g1_loop.hpp"

using namespace uslc_embedded;

namespace {
rt::StaticWorkspace<float, kG1Capacity, uslc_policy_data::widest> workspace;
rt::SelfTuningPid<float> controller;
}  // namespace

volatile float sensor_register;
volatile float actuator_register;
volatile float setpoint_register;
volatile unsigned tune_request;

int main() {
  if (controller.setup(g1_settings<float>(), uslc_policy_data::view<float>(), workspace.view()) !=
      rt::SetupError::ok)
    return 1;
  for (;;) {  // one pass per 1 kHz timer tick
    if (tune_request) {
      tune_request = 0;
      controller.start();
    }
    actuator_register = controller.update(setpoint_register, sensor_register, 1e-3f);
    if (controller.status() == rt::Status::done) controller.commit();
  }
}
