// Host stand-in for the parts of the Arduino-ESP32 API the app uses, with the same signatures,
// so that tests/test_firmware_app.py can type-check src/*.cpp with g++ (-fsyntax-only). It is
// not the real core: the real build needs PlatformIO and the ESP32 toolchain.
#pragma once
#include <cstddef>
#include <cstdint>
#include <cstdio>

unsigned long millis();
void delay(uint32_t ms);
int analogRead(uint8_t pin);
void analogReadResolution(uint8_t bits);
typedef enum { ADC_0db, ADC_2_5db, ADC_6db, ADC_11db } adc_attenuation_t;
void analogSetPinAttenuation(uint8_t pin, adc_attenuation_t attenuation);

class HardwareSerial {
 public:
  int available();
  int read();
  size_t println(const char* text);
  size_t printf(const char* format, ...) __attribute__((format(printf, 2, 3)));
  void flush();
};
extern HardwareSerial Serial;

class EspClass {
 public:
  void restart();
};
extern EspClass ESP;

typedef void (*TaskFunction_t)(void*);
typedef void* TaskHandle_t;
typedef unsigned int UBaseType_t;
typedef int BaseType_t;
typedef uint32_t TickType_t;
void vTaskDelay(TickType_t ticks);
BaseType_t xTaskCreatePinnedToCore(TaskFunction_t fn, const char* name, uint32_t stack, void* arg,
                                   UBaseType_t priority, TaskHandle_t* handle, BaseType_t core);
