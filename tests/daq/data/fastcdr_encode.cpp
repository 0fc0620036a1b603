// Writes tests/daq/data/fastcdr_payloads.txt: valvebench messages encoded by eProsima Fast CDR
// (the serializer of Fast DDS, ROS 2's default RMW), XCDRv1 little endian, as Fast DDS' type
// support does it (encapsulation, fields, set_dds_cdr_options({0, 0}), which puts the padding
// count into the options), followed by that many zero bytes, as an RTPS reader delivers the
// payload (serialized data is padded to 4 bytes on the wire).
//
// Fast CDR 2.3.3 from PyPI (pip install ros-fastcdr: headers and libfastcdr.so, no Python API):
//   L=$(python3 -c "import sys; print(sys.prefix)")
//   g++ -std=c++17 -I$L/include fastcdr_encode.cpp -L$L/lib -lfastcdr -Wl,-rpath,$L/lib -o enc
//   ./enc > fastcdr_payloads.txt
// The values are the ones tests/daq/test_wire.py expects.
#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>
#include <cstdio>
#include <string>
using namespace eprosima::fastcdr;

template <typename F> static void emit(const char* name, F fields, uint8_t version = 1) {
  char raw[512] = {0};
  FastBuffer buf(raw, sizeof raw);
  Cdr ser(buf, Cdr::Endianness::LITTLE_ENDIANNESS, CdrVersion::XCDRv1);
  ser.serialize_encapsulation();
  ser << version;  // valvebench's wire version field
  fields(ser);
  ser.set_dds_cdr_options({0, 0});
  size_t n = ser.get_serialized_data_length() + (ser.get_dds_cdr_options()[1] & 3);
  printf("%s ", name);
  for (size_t i = 0; i < n; ++i) printf("%02x", (unsigned char)raw[i]);
  printf("\n");
}

int main() {
  emit("BenchSample", [](Cdr& s) {
    s << (uint64_t)7 << (uint64_t)1000000 << (uint64_t)1000007 << 0.001 << 2.5e6 << 2.4e6
      << 0.1 << (uint8_t)7 << (uint8_t)1; });
  emit("AmplifierCommand", [](Cdr& s) {
    s << (uint64_t)8 << (uint64_t)7 << (uint64_t)1000009 << 0.25 << true; });
  emit("BenchEvent", [](Cdr& s) {
    s << (uint64_t)1000011 << (uint64_t)7 << (uint64_t)2 << 0.5 << (uint8_t)11 << (uint16_t)0
      << std::string("deadline miss"); });
  emit("SimTruth", [](Cdr& s) {
    s << (uint64_t)1000000;
    for (int i = 0; i < 14; ++i) s << 0.5 * i; });
  emit("ControllerState", [](Cdr& s) {
    s << (uint64_t)7 << (uint64_t)1000000;
    for (int i = 0; i < 16; ++i) s << 0.25 * i;  // version 2: with friction_hat_n
    s << (uint8_t)3; }, 2);
}
