#ifndef PADFW_PAD_VERSION_H
#define PADFW_PAD_VERSION_H

#define PAD_FW_VERSION_MAJOR 0u
#define PAD_FW_VERSION_MINOR 1u
#define PAD_FW_VERSION_PATCH 0u
#define PAD_FW_VERSION_STRING "0.1.0"
#define PAD_FW_VENDOR "tland"
#define PAD_FW_PRODUCT "padfw"

#endif
